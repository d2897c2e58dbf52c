"""The run summary's chair figures (issue 10): medians over the loaded window, with their spread.

The loaded window: the frames in which both pads carry load (the subject sits). Support (% BW)
and each pad's CoP (mat coordinates, m) are summarised by the median, the 10th and 90th
percentiles and the frame-to-frame standard deviation; the last frame's support is kept under
`support_pct_last_frame`, a name that says what it is.
"""

from __future__ import annotations

import numpy as np

from exo_core.estimation.estimator import FrameEstimate


class LoadedWindowSummary:
    def __init__(self) -> None:
        self._support: list[float] = []
        self._cop: dict[str, list[np.ndarray]] = {}
        self._modes: dict[str, int] = {}
        self._last: float | None = None

    def add(self, estimate: FrameEstimate) -> None:
        self._last = float(estimate.support_pct)
        self._modes[estimate.diagnostics.mode] = self._modes.get(estimate.diagnostics.mode, 0) + 1
        if not all(p.active_cells > 0 and np.all(np.isfinite(p.cop[:2])) for p in estimate.pads.values()):
            return
        self._support.append(float(estimate.support_pct))
        for side, pad in estimate.pads.items():
            self._cop.setdefault(side, []).append(pad.cop[:2].copy())

    @property
    def frames(self) -> int:
        return len(self._support)

    def values(self) -> dict[str, str]:
        out: dict[str, str] = {f"frames_mode:{m}": str(n) for m, n in self._modes.items()}
        if self._last is not None:
            out["support_pct_last_frame"] = f"{self._last:.2f}"
        out["loaded_frames"] = str(self.frames)
        if not self._support:
            return out
        s = np.array(self._support)
        out |= {"support_pct_median": f"{np.median(s):.2f}", "support_pct_p10": f"{np.percentile(s, 10):.2f}",
                "support_pct_p90": f"{np.percentile(s, 90):.2f}", "support_pct_sd": f"{np.std(s):.2f}"}
        for side, cops in self._cop.items():
            c = np.array(cops)
            for k, axis in enumerate("xy"):
                out[f"cop_{side}_{axis}_m_median"] = f"{np.median(c[:, k]):.4f}"
                out[f"cop_{side}_{axis}_m_p10"] = f"{np.percentile(c[:, k], 10):.4f}"
                out[f"cop_{side}_{axis}_m_p90"] = f"{np.percentile(c[:, k], 90):.4f}"
        return out


__all__ = ["LoadedWindowSummary"]
