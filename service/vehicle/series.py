"""Per-sample time series of one vehicle, for ``analyze`` reports (attached only there)."""

from __future__ import annotations

KEYS = (
    "t", "own", "ap", "gyro_err",  # at each autopilot comparison
    "truth_t", "truth", "own_at_truth", "angle_t", "angle", "gyro_angle",  # at each truth
    "ap_at_truth",
    "dr_t", "dr_planar", "dr_strapdown", "gps_ned",  # at each GPS fix
)  # fmt: skip


class SeriesRecorder:
    """Lists by name (``recorder["own"]``); session time in s, angles in rad, NED in m."""

    def __init__(self) -> None:
        self._data: dict[str, list] = {k: [] for k in KEYS}

    def __getitem__(self, key: str) -> list:
        return self._data[key]

    def comparison(self, ts: float, own, ap, gyro_errs: dict | None, propagators) -> None:
        d = self._data
        d["t"].append(ts)
        d["own"].append(own)
        d["ap"].append(ap)
        if gyro_errs is not None:
            d["gyro_err"].append((ts, *(gyro_errs.get(n) for n in propagators)))

    def truth(self, ts: float, truth_e, own_e, angle: float, gyro_angles: dict) -> None:
        d = self._data
        d["angle_t"].append(ts)
        d["angle"].append(angle)
        d["gyro_angle"].append(gyro_angles)
        d["truth_t"].append(ts)
        d["truth"].append(truth_e)
        d["own_at_truth"].append(own_e)

    def autopilot_at_truth(self, ts: float, ap_e) -> None:
        self._data["ap_at_truth"].append((ts, *ap_e))

    def fix(self, ts: float, ned, planar, strapdown) -> None:
        d = self._data
        d["dr_t"].append(ts)
        d["gps_ned"].append(ned)
        d["dr_planar"].append(planar)
        d["dr_strapdown"].append(strapdown)
