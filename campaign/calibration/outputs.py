"""What `cts calibrate` writes, checked before anything moves and written whole (issue 26).

Before the first motion (pots) or the first fit (geometry), `RigOutput.prepare`
refuses an `--out` that is the `--rig` file itself, or any output that exists,
unless `--force`; and it tries the edit the calibration will make with the
values as they are, so that a layout the editor cannot change is known then
(the calibrated file is then written whole, with one line saying why, instead
of failing after the sweep). Every file is written through
`campaign.files.write_whole`: a full disk leaves the user's file as it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from campaign import output
from campaign.calibration.rigtext import Change, apply_changes, check_editable, render_whole
from campaign.errors import InvalidInput, RunFailed
from campaign.files import check_outputs, same_file, write_whole


@dataclass
class RigOutput:
    """The calibrated rig file to come: where it goes and whether the rig file's own text
    can carry the changes (`uneditable`: why not, '' when it can)."""

    rig_path: Path
    text: str
    out: Path | None
    force: bool
    uneditable: str = ""

    @classmethod
    def prepare(
        cls,
        rig_path: Path,
        text: str,
        out: Path | None,
        force: bool,
        stand_ins: list[Change],
        others: list[tuple[str, Path | None]],
    ) -> RigOutput:
        """Every check that needs nothing measured: raise before anything moves."""
        if out is not None and same_file(out, rig_path) and not force:
            raise InvalidInput(
                f"--out {out} is the --rig file itself: write the calibrated file beside it "
                "and compare (--force replaces the rig file, atomically)"
            )
        outputs = [("rig file", out if out is None or not same_file(out, rig_path) else None)]
        check_outputs([*outputs, *others], force)
        reason = check_editable(text, stand_ins) if out is not None else ""
        return cls(rig_path, text, out, force, reason)

    def render(self, changes: list[Change], stamp: str) -> str:
        """The calibrated rig file's text: the rig file edited, or written whole."""
        if not self.uneditable:
            return apply_changes(self.text, changes, stamp)[0]
        header = (
            f"{stamp}, from {self.rig_path}, written whole: that file's layout cannot be\n"
            f"edited in place ({self.uneditable}), so its comments are not kept here."
        )
        return render_whole(self.text, changes, header)

    def write(self, new_text: str) -> Path:
        """Validated as any rig file is, then written whole; returns where."""
        from schemas.rig import RigFile
        from schemas.source import SourceError, load_yaml
        from schemas.validation import validate_doc

        assert self.out is not None
        try:
            validate_doc(RigFile, load_yaml(new_text, str(self.out))).to_rig()
        except (SourceError, ValueError) as exc:
            raise RunFailed(f"the calibrated rig file would not load: {exc}") from None
        write_whole(self.out, new_text, replace=self.force)
        if self.uneditable:
            output.message(
                f"cts: {self.rig_path} cannot be edited in place ({self.uneditable}): "
                f"{self.out} is the calibrated rig file written whole, without its comments"
            )
        return self.out
