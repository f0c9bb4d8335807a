"""Per-sample time series of one vehicle, for ``analyze`` reports (attached only there)."""

from __future__ import annotations

KEYS = (
    "t", "vt", "segment", "own", "ap", "gyro_err",  # at each autopilot comparison
    "truth_t", "truth_vt", "truth_segment", "truth", "own_at_truth", "angle_t", "angle",
    "gyro_angle",  # at each truth sample scored
    "ap_at_truth",
    "dr_t", "dr_planar", "dr_strapdown", "gps_ned",  # at each GPS fix
    "dcm_t", "dcm",  # at each onboard DCM report (AHRS2)
)  # fmt: skip


class SeriesRecorder:
    """Lists by name (``recorder["own"]``); session time in s, angles in rad, NED in m."""

    def __init__(self) -> None:
        self._data: dict[str, list] = {k: [] for k in KEYS}
        self.segment = 0  # the pipeline's, kept up to date across reboots

    def __getitem__(self, key: str) -> list:
        return self._data[key]

    def comparison(
        self, ts: float, own, ap, gyro_errs: dict | None, propagators, t: float | None = None
    ) -> None:
        """``ts`` session time, ``t`` vehicle time (s) of the IMU sample compared."""
        d = self._data
        d["t"].append(ts)
        d["vt"].append(t)
        d["segment"].append(self.segment)
        d["own"].append(own)
        d["ap"].append(ap)
        if gyro_errs is not None:
            d["gyro_err"].append((ts, *(gyro_errs.get(n) for n in propagators)))

    def truth(
        self, ts: float, truth_e, own_e, angle: float, gyro_angles: dict, t: float | None = None
    ) -> None:
        d = self._data
        d["truth_vt"].append(t)
        d["truth_segment"].append(self.segment)
        d["angle_t"].append(ts)
        d["angle"].append(angle)
        d["gyro_angle"].append(gyro_angles)
        d["truth_t"].append(ts)
        d["truth"].append(truth_e)
        d["own_at_truth"].append(own_e)

    def autopilot_at_truth(self, ts: float, ap_e) -> None:
        self._data["ap_at_truth"].append((ts, *ap_e))

    def onboard(self, ts: float, euler) -> None:
        """The autopilot's onboard DCM (3-2-1 roll, pitch, yaw, rad) at session time ``ts``."""
        self._data["dcm_t"].append(ts)
        self._data["dcm"].append(euler)

    def fix(self, ts: float, ned, planar, strapdown) -> None:
        d = self._data
        d["dr_t"].append(ts)
        d["gps_ned"].append(ned)
        d["dr_planar"].append(planar)
        d["dr_strapdown"].append(strapdown)


SERIES_COLUMNS = (
    "t", "segment", "own_roll", "own_pitch", "own_yaw", "ap_roll", "ap_pitch", "ap_yaw",
    "truth_roll", "truth_pitch", "truth_yaw",
)  # fmt: skip


def series_rows(rec: SeriesRecorder):
    """The rows of ``analyze --series``, in time order: one per autopilot comparison (ours
    and the autopilot's at our IMU sample) and one per truth sample scored (ours and the
    autopilot's interpolated to it). Vehicle time in s, angles in rad, None where absent."""
    d = rec._data
    ap_at = {row[0]: row[1:] for row in d["ap_at_truth"]}  # by session time
    rows = [
        (ts, (vt, seg, *own, *ap, None, None, None))
        for ts, vt, seg, own, ap in zip(
            d["t"], d["vt"], d["segment"], d["own"], d["ap"], strict=True
        )
    ]
    for ts, vt, seg, tr, own in zip(
        d["truth_t"], d["truth_vt"], d["truth_segment"], d["truth"], d["own_at_truth"], strict=True
    ):
        ap = ap_at.get(ts, (None, None, None))
        rows.append((ts, (vt, seg, *own, *ap, *tr)))
    rows.sort(key=lambda r: r[0])
    for _, row in rows:
        yield row
