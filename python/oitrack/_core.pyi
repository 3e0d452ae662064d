"""
oitrack native core (C++/Eigen): model, filter, optical, calibration, io, sim
"""
from __future__ import annotations
import collections.abc
import enum
import numpy
import numpy.typing
import typing
__all__: list[str] = ['AssociationColumns', 'BroadConfig', 'Chessboard', 'CorrectionSource', 'DecodedStream', 'DecoderStats', 'EstimatorKind', 'FLAG_BATCH_REJECTED', 'FLAG_COASTING', 'FLAG_CORRECTED', 'FLAG_DIVERGED', 'FLAG_JUST_INITIALISED', 'FLAG_LATE_CORRECTION', 'FLAG_LOST', 'FLAG_REINITIALISED', 'FilterHealth', 'FinalState', 'FrameCounts', 'FrameOutcome', 'GravityBias', 'GravityEstimate', 'HandheldParams', 'Occlusion', 'PoseStatus', 'RailParams', 'Rejection', 'ReplayColumns', 'ReplayStats', 'ScenarioConfig', 'ScenarioData', 'SensorUnitCalibration', 'Similarity', 'SinusoidParams', 'StaticParams', 'StatusReason', 'StreamDecoder', 'ToolDesignReport', 'ToolLabeling', 'TrackerOptions', 'TrackerStats', 'broad_to_stream', 'calibrate_mono_images', 'calibrate_points', 'calibrate_points_stereo', 'calibrate_sensor_unit', 'calibrate_stereo_images', 'calibration_flags', 'camera_project', 'check_tool_design', 'crc16', 'decode', 'encode_frame', 'estimate_gravity', 'estimate_gravity_and_bias', 'estimation_errors', 'estimator_name', 'find_chessboard', 'format_tum', 'pair_images', 'read_target', 'read_tum', 'replay', 'rig_validate', 'scan_frames', 'sim_default_rig', 'simulate', 'triangulate_dlt', 'typical_working_distance', 'umeyama', 'write_tum']
class FrameCounts:
    """
    Frames by type (io/wire_decoder.hpp FrameCounts), read-only.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('imu', 'camera', 'resolver', 'text', 'unknown', 'total')
    @staticmethod
    def from_dict(d: dict) -> FrameCounts:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> FrameCounts:
        ...
    def __deepcopy__(self, memo: dict) -> FrameCounts:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A FrameCounts with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> FrameCounts:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> FrameCounts:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def camera(self) -> int:
        ...
    @property
    def imu(self) -> int:
        ...
    @property
    def resolver(self) -> int:
        ...
    @property
    def text(self) -> int:
        ...
    @property
    def total(self) -> int:
        """
        all of them
        """
    @property
    def unknown(self) -> int:
        """
        all types a v1 reader does not know
        """
class DecoderStats:
    """
    The wire decoder's counters (io/wire_decoder.hpp DecoderStats), read-only.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('bytes', 'frames_by_type', 'crc_errors', 'malformed', 'lost', 'lost_by_type', 'late_dropped', 'time_outliers', 'wraps', 'garbage_bytes', 'truncated', 'device_resets', 'summary')
    @staticmethod
    def from_dict(d: dict) -> DecoderStats:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> DecoderStats:
        ...
    def __deepcopy__(self, memo: dict) -> DecoderStats:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A DecoderStats with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> DecoderStats:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> DecoderStats:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def bytes(self) -> int:
        """
        bytes fed
        """
    @property
    def crc_errors(self) -> int:
        ...
    @property
    def device_resets(self) -> int:
        """
        device resets recognised
        """
    @property
    def frames(self) -> FrameCounts:
        """
        Same as frames_by_type.
        """
    @property
    def frames_by_type(self) -> FrameCounts:
        """
        frames emitted, by type
        """
    @property
    def garbage_bytes(self) -> int:
        """
        skipped while searching for sync
        """
    @property
    def late_dropped(self) -> int:
        """
        frames more than 100 ms late: dropped
        """
    @property
    def lost(self) -> int:
        """
        sequence gaps: frames that never arrived intact
        """
    @property
    def lost_by_type(self) -> FrameCounts:
        ...
    @property
    def malformed(self) -> int:
        """
        CRC fine, length wrong for the type
        """
    @property
    def summary(self) -> str:
        """
        one line for a log
        """
    @property
    def time_outliers(self) -> int:
        """
        frames stamped far ahead that their type did not follow: dropped
        """
    @property
    def truncated(self) -> int:
        """
        partial frame at the end of the input
        """
    @property
    def wraps(self) -> int:
        """
        device clock wrap-arounds seen
        """
class StreamDecoder:
    """
    The wire decoder (io/wire_decoder.hpp) fed in pieces of any size, e.g. from a serial port: the same resynchronisation, CRC, length, sequence and lateness rules as decode() and oitrack-rt.
    """
    def __init__(self, n_cameras: typing.SupportsInt | typing.SupportsIndex = 2) -> None:
        """
        n_cameras: the rig's (it fixes a CAMERA payload's layout).
        """
    def feed(self, data: typing.Any) -> int:
        """
        Feed bytes; returns the number of frames they completed.
        """
    def finish(self) -> int:
        """
        End of input: frames behind a partial one are still counted; returns their number.
        """
    @property
    def n_cameras(self) -> int:
        ...
    @property
    def stats(self) -> DecoderStats:
        """
        a copy of the counters
        """
class DecodedStream:
    """
    decode()'s result: the frames of a recording as numpy columns, by type.
    """
    fields: typing.ClassVar[tuple] = ('imu_t', 'imu_seq', 'imu_gyro', 'imu_accel', 'camera_t', 'camera_seq', 'camera_blobs', 'resolver_t', 'resolver_seq', 'resolver_um', 'text', 'stats')
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __iter__(self) -> collections.abc.Iterator:
        """
        The column names.
        """
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def keys(self) -> list[str]:
        """
        The column names (read access by name: res[name]).
        """
    @property
    def camera_blobs(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m, cameras, slots, 3) float64: x_px, y_px, size; NaN for an empty slot (frames padded to the widest)
        """
    @property
    def camera_seq(self) -> numpy.typing.NDArray[numpy.uint16]:
        """
        (m,) uint16
        """
    @property
    def camera_t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m,) s
        """
    @property
    def imu_accel(self) -> numpy.typing.NDArray[numpy.int16]:
        """
        (n, 3) int16 counts
        """
    @property
    def imu_gyro(self) -> numpy.typing.NDArray[numpy.int16]:
        """
        (n, 3) int16 counts
        """
    @property
    def imu_seq(self) -> numpy.typing.NDArray[numpy.uint16]:
        """
        (n,) uint16
        """
    @property
    def imu_t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n,) s
        """
    @property
    def resolver_seq(self) -> numpy.typing.NDArray[numpy.uint16]:
        """
        (r,) uint16
        """
    @property
    def resolver_t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (r,) s
        """
    @property
    def resolver_um(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (r,) int32 µm
        """
    @property
    def stats(self) -> DecoderStats:
        """
        the decoder's counters
        """
    @property
    def text(self) -> list[tuple[float, str]]:
        """
        the TEXT frames: a list of (t, text)
        """
class Occlusion:
    """
    Hide markers from cameras for t0 <= t < t1 (seconds since the start); masks: None for all, a list of indices, or an int bit mask.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('t0', 't1', 'markers', 'cameras')
    @staticmethod
    def from_dict(d: dict) -> Occlusion:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> Occlusion:
        ...
    def __deepcopy__(self, memo: dict) -> Occlusion:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A Occlusion with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> Occlusion:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> Occlusion:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def cameras(self) -> list[int] | None:
        """
        None: all
        """
    @cameras.setter
    def cameras(self, arg1: list[int] | int | str | None) -> None:
        ...
    @property
    def markers(self) -> list[int] | None:
        """
        None: all
        """
    @markers.setter
    def markers(self, arg1: list[int] | int | str | None) -> None:
        ...
    @property
    def t0(self) -> float:
        """
        s since the start
        """
    @t0.setter
    def t0(self, arg1: float) -> None:
        ...
    @property
    def t1(self) -> float:
        """
        s since the start
        """
    @t1.setter
    def t1(self, arg1: float) -> None:
        ...
class StaticParams:
    """
    A tool held still.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('p', 'q')
    @staticmethod
    def from_dict(d: dict) -> StaticParams:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> StaticParams:
        ...
    def __deepcopy__(self, memo: dict) -> StaticParams:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A StaticParams with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> StaticParams:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> StaticParams:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def p(self) -> tuple[float, ...]:
        """
        C, m
        """
    @p.setter
    def p(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def q(self) -> tuple[float, float, float, float]:
        """
        body -> C, scalar last
        """
    @q.setter
    def q(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
class RailParams:
    """
    The paper's rail: min-jerk strokes with pauses, carriage wobble while moving.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('origin', 'direction', 'attitude', 'half_length', 'min_stroke', 'min_speed', 'max_speed', 'max_accel', 'min_pause', 'max_pause', 'rest_start', 'wobble_position', 'wobble_angle', 'wobble_f_lo', 'wobble_f_hi')
    @staticmethod
    def from_dict(d: dict) -> RailParams:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> RailParams:
        ...
    def __deepcopy__(self, memo: dict) -> RailParams:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A RailParams with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> RailParams:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> RailParams:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def attitude(self) -> tuple[float, float, float, float]:
        """
        carriage attitude body -> C, scalar last
        """
    @attitude.setter
    def attitude(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def direction(self) -> tuple[float, ...]:
        """
        C (normalised)
        """
    @direction.setter
    def direction(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def half_length(self) -> float:
        """
        m, carriage travel +-half_length
        """
    @half_length.setter
    def half_length(self, arg1: float) -> None:
        ...
    @property
    def max_accel(self) -> float:
        """
        m/s2, caps short fast strokes
        """
    @max_accel.setter
    def max_accel(self, arg1: float) -> None:
        ...
    @property
    def max_pause(self) -> float:
        """
        s
        """
    @max_pause.setter
    def max_pause(self, arg1: float) -> None:
        ...
    @property
    def max_speed(self) -> float:
        """
        m/s
        """
    @max_speed.setter
    def max_speed(self, arg1: float) -> None:
        ...
    @property
    def min_pause(self) -> float:
        """
        s
        """
    @min_pause.setter
    def min_pause(self, arg1: float) -> None:
        ...
    @property
    def min_speed(self) -> float:
        """
        m/s, peak speeds of the strokes drawn in [min_speed, max_speed]
        """
    @min_speed.setter
    def min_speed(self, arg1: float) -> None:
        ...
    @property
    def min_stroke(self) -> float:
        """
        m
        """
    @min_stroke.setter
    def min_stroke(self, arg1: float) -> None:
        ...
    @property
    def origin(self) -> tuple[float, ...]:
        """
        rail centre in C, m
        """
    @origin.setter
    def origin(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def rest_start(self) -> float:
        """
        s at rest first
        """
    @rest_start.setter
    def rest_start(self, arg1: float) -> None:
        ...
    @property
    def wobble_angle(self) -> float:
        """
        rad at max speed
        """
    @wobble_angle.setter
    def wobble_angle(self, arg1: float) -> None:
        ...
    @property
    def wobble_f_hi(self) -> float:
        """
        Hz
        """
    @wobble_f_hi.setter
    def wobble_f_hi(self, arg1: float) -> None:
        ...
    @property
    def wobble_f_lo(self) -> float:
        """
        Hz
        """
    @wobble_f_lo.setter
    def wobble_f_lo(self, arg1: float) -> None:
        ...
    @property
    def wobble_position(self) -> float:
        """
        m at max speed
        """
    @wobble_position.setter
    def wobble_position(self, arg1: float) -> None:
        ...
class SinusoidParams:
    """
    One translation axis (C) and optionally one rotation axis (B).
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('center', 'attitude', 'axis', 'frequency', 'amplitude', 'rotation_axis', 'rotation_frequency', 'rotation_amplitude', 'phase', 'rest_start', 'ramp')
    @staticmethod
    def from_dict(d: dict) -> SinusoidParams:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> SinusoidParams:
        ...
    def __deepcopy__(self, memo: dict) -> SinusoidParams:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A SinusoidParams with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> SinusoidParams:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> SinusoidParams:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def amplitude(self) -> float:
        """
        m
        """
    @amplitude.setter
    def amplitude(self, arg1: float) -> None:
        ...
    @property
    def attitude(self) -> tuple[float, float, float, float]:
        """
        scalar last
        """
    @attitude.setter
    def attitude(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def axis(self) -> tuple[float, ...]:
        """
        translation direction in C
        """
    @axis.setter
    def axis(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def center(self) -> tuple[float, ...]:
        """
        C, m
        """
    @center.setter
    def center(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def frequency(self) -> float:
        """
        Hz
        """
    @frequency.setter
    def frequency(self, arg1: float) -> None:
        ...
    @property
    def phase(self) -> float:
        """
        rad, both
        """
    @phase.setter
    def phase(self, arg1: float) -> None:
        ...
    @property
    def ramp(self) -> float:
        """
        s
        """
    @ramp.setter
    def ramp(self, arg1: float) -> None:
        ...
    @property
    def rest_start(self) -> float:
        """
        s at rest, then a C2 fade-in
        """
    @rest_start.setter
    def rest_start(self, arg1: float) -> None:
        ...
    @property
    def rotation_amplitude(self) -> float:
        """
        rad; 0: no rotation
        """
    @rotation_amplitude.setter
    def rotation_amplitude(self, arg1: float) -> None:
        ...
    @property
    def rotation_axis(self) -> tuple[float, ...]:
        """
        B
        """
    @rotation_axis.setter
    def rotation_axis(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def rotation_frequency(self) -> float:
        """
        Hz
        """
    @rotation_frequency.setter
    def rotation_frequency(self, arg1: float) -> None:
        ...
class HandheldParams:
    """
    Sums of sinusoids in a band, a few cm and +-25 deg, after a rest.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('center', 'attitude', 'position_amplitude', 'angle_amplitude', 'f_lo', 'f_hi', 'components', 'exponent', 'rest_start', 'ramp')
    @staticmethod
    def from_dict(d: dict) -> HandheldParams:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> HandheldParams:
        ...
    def __deepcopy__(self, memo: dict) -> HandheldParams:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A HandheldParams with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> HandheldParams:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> HandheldParams:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def angle_amplitude(self) -> float:
        """
        rad bound per axis
        """
    @angle_amplitude.setter
    def angle_amplitude(self, arg1: float) -> None:
        ...
    @property
    def attitude(self) -> tuple[float, float, float, float]:
        """
        scalar last
        """
    @attitude.setter
    def attitude(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def center(self) -> tuple[float, ...]:
        """
        C, m
        """
    @center.setter
    def center(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def components(self) -> int:
        """
        sinusoids per axis
        """
    @components.setter
    def components(self, arg1: int) -> None:
        ...
    @property
    def exponent(self) -> float:
        """
        amplitude ~ f^-exponent
        """
    @exponent.setter
    def exponent(self, arg1: float) -> None:
        ...
    @property
    def f_hi(self) -> float:
        """
        Hz
        """
    @f_hi.setter
    def f_hi(self, arg1: float) -> None:
        ...
    @property
    def f_lo(self) -> float:
        """
        Hz
        """
    @f_lo.setter
    def f_lo(self, arg1: float) -> None:
        ...
    @property
    def position_amplitude(self) -> float:
        """
        m bound per axis
        """
    @position_amplitude.setter
    def position_amplitude(self, arg1: float) -> None:
        ...
    @property
    def ramp(self) -> float:
        """
        s
        """
    @ramp.setter
    def ramp(self, arg1: float) -> None:
        ...
    @property
    def rest_start(self) -> float:
        """
        s
        """
    @rest_start.setter
    def rest_start(self, arg1: float) -> None:
        ...
class ScenarioConfig:
    """
    A simulated recording's configuration (sim/scenario.hpp). None: the engine's default (the rig's noise figures, random initial biases, ...). Times are seconds since the start.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('kind', 'duration', 'seed', 'imu_rate', 'camera_rate', 'camera_phase', 'readout_delay', 'gyro_noise', 'accel_noise', 'gyro_bias_walk', 'accel_bias_walk', 'pixel_noise', 'accel_bias', 'gyro_bias', 'occlusions', 'spurious_rate', 'slots', 'resolver_rate', 'gravity_in_rig', 'gravity', 'boot_banner', 't0_us', 'imu_count_limit', 'device_reset_at', 'reset_gap', 'reset_t0_us', 'reset_banner', 'clock_jump_at', 'clock_jump_by', 'saturate_from', 'saturate_duration', 'blackout_from', 'blackout_duration', 'camera_stamp_offset', 'rig_marker_offset', 'rig', 'static', 'rail', 'sinusoid', 'handheld')
    seed: int
    @staticmethod
    def from_dict(d: dict) -> ScenarioConfig:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> ScenarioConfig:
        ...
    def __deepcopy__(self, memo: dict) -> ScenarioConfig:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A ScenarioConfig with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> ScenarioConfig:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> ScenarioConfig:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def accel_bias(self) -> tuple[float, ...] | None:
        """
        initial, B, m/s2; None: random
        """
    @accel_bias.setter
    def accel_bias(self, arg1: collections.abc.Sequence[float] | None) -> None:
        ...
    @property
    def accel_bias_walk(self) -> float | None:
        """
        m/s3/sqrt(Hz); None: the rig's
        """
    @accel_bias_walk.setter
    def accel_bias_walk(self, arg1: float | None) -> None:
        ...
    @property
    def accel_noise(self) -> float | None:
        """
        m/s2/sqrt(Hz); None: the rig's
        """
    @accel_noise.setter
    def accel_noise(self, arg1: float | None) -> None:
        ...
    @property
    def blackout_duration(self) -> float:
        """
        ... for this long, s
        """
    @blackout_duration.setter
    def blackout_duration(self, arg1: float) -> None:
        ...
    @property
    def blackout_from(self) -> float | None:
        """
        fault: no blobs in any camera ... (None: off)
        """
    @blackout_from.setter
    def blackout_from(self, arg1: float | None) -> None:
        ...
    @property
    def boot_banner(self) -> bool:
        """
        a TEXT frame first
        """
    @boot_banner.setter
    def boot_banner(self, arg1: bool) -> None:
        ...
    @property
    def camera_phase(self) -> float:
        """
        s, first exposure after the start
        """
    @camera_phase.setter
    def camera_phase(self, arg1: float) -> None:
        ...
    @property
    def camera_rate(self) -> float:
        """
        Hz, any ratio to the IMU rate
        """
    @camera_rate.setter
    def camera_rate(self, arg1: float) -> None:
        ...
    @property
    def camera_stamp_offset(self) -> float:
        """
        s, CAMERA stamps - true exposure (|.| <= 0.05)
        """
    @camera_stamp_offset.setter
    def camera_stamp_offset(self, arg1: float) -> None:
        ...
    @property
    def clock_jump_at(self) -> float | None:
        """
        fault: the device clock jumps forward ... (None: off)
        """
    @clock_jump_at.setter
    def clock_jump_at(self, arg1: float | None) -> None:
        ...
    @property
    def clock_jump_by(self) -> float:
        """
        ... by this many seconds (> 0, at most 86400)
        """
    @clock_jump_by.setter
    def clock_jump_by(self, arg1: float) -> None:
        ...
    @property
    def device_reset_at(self) -> float | None:
        """
        fault: the device restarts (None: off)
        """
    @device_reset_at.setter
    def device_reset_at(self, arg1: float | None) -> None:
        ...
    @property
    def duration(self) -> float:
        """
        s
        """
    @duration.setter
    def duration(self, arg1: float) -> None:
        ...
    @property
    def gravity(self) -> tuple[float, ...] | None:
        """
        G in C; None: the rig's, else [0, 9.81, 0]
        """
    @gravity.setter
    def gravity(self, arg1: collections.abc.Sequence[float] | None) -> None:
        ...
    @property
    def gravity_in_rig(self) -> bool:
        """
        False: the tracker must estimate gravity at rest
        """
    @gravity_in_rig.setter
    def gravity_in_rig(self, arg1: bool) -> None:
        ...
    @property
    def gyro_bias(self) -> tuple[float, ...] | None:
        """
        initial, B, rad/s; None: random
        """
    @gyro_bias.setter
    def gyro_bias(self, arg1: collections.abc.Sequence[float] | None) -> None:
        ...
    @property
    def gyro_bias_walk(self) -> float | None:
        """
        rad/s2/sqrt(Hz); None: the rig's
        """
    @gyro_bias_walk.setter
    def gyro_bias_walk(self, arg1: float | None) -> None:
        ...
    @property
    def gyro_noise(self) -> float | None:
        """
        rad/s/sqrt(Hz); None: the rig's
        """
    @gyro_noise.setter
    def gyro_noise(self, arg1: float | None) -> None:
        ...
    @property
    def handheld(self) -> HandheldParams:
        """
        kind handheld
        """
    @handheld.setter
    def handheld(self, arg1: HandheldParams) -> None:
        ...
    @property
    def imu_count_limit(self) -> int:
        """
        IMU saturation, counts
        """
    @imu_count_limit.setter
    def imu_count_limit(self, arg1: int) -> None:
        ...
    @property
    def imu_rate(self) -> float:
        """
        Hz
        """
    @imu_rate.setter
    def imu_rate(self, arg1: float) -> None:
        ...
    @property
    def kind(self) -> str:
        """
        static, rail, sinusoid or handheld
        """
    @kind.setter
    def kind(self, arg1: str) -> None:
        ...
    @property
    def occlusions(self) -> list[Occlusion]:
        """
        a list of Occlusion (a copy: assign it again)
        """
    @occlusions.setter
    def occlusions(self, arg1: list[Occlusion]) -> None:
        ...
    @property
    def pixel_noise(self) -> float | None:
        """
        px; None: the rig's
        """
    @pixel_noise.setter
    def pixel_noise(self, arg1: float | None) -> None:
        ...
    @property
    def rail(self) -> RailParams:
        """
        kind rail
        """
    @rail.setter
    def rail(self, arg1: RailParams) -> None:
        ...
    @property
    def readout_delay(self) -> float:
        """
        s, 0 ... 0.1
        """
    @readout_delay.setter
    def readout_delay(self, arg1: float) -> None:
        ...
    @property
    def reset_banner(self) -> bool:
        """
        False: no boot banner after the reset
        """
    @reset_banner.setter
    def reset_banner(self, arg1: bool) -> None:
        ...
    @property
    def reset_gap(self) -> float:
        """
        s without any frame while it reboots
        """
    @reset_gap.setter
    def reset_gap(self, arg1: float) -> None:
        ...
    @property
    def reset_t0_us(self) -> int:
        """
        device clock when it is back
        """
    @reset_t0_us.setter
    def reset_t0_us(self, arg1: int) -> None:
        ...
    @property
    def resolver_rate(self) -> float:
        """
        Hz, rail only (0: none)
        """
    @resolver_rate.setter
    def resolver_rate(self, arg1: float) -> None:
        ...
    @property
    def rig(self) -> dict[str, typing.Any] | None:
        """
        a rig file (dict or JSON text); None: the simulator's
        """
    @rig.setter
    def rig(self, arg1: dict[str, typing.Any] | str | None) -> None:
        ...
    @property
    def rig_marker_offset(self) -> tuple[float, ...]:
        """
        m, B: the rig file's markers - the true ones
        """
    @rig_marker_offset.setter
    def rig_marker_offset(self, arg1: collections.abc.Sequence[float]) -> None:
        ...
    @property
    def saturate_duration(self) -> float:
        """
        ... for this long, s
        """
    @saturate_duration.setter
    def saturate_duration(self, arg1: float) -> None:
        ...
    @property
    def saturate_from(self) -> float | None:
        """
        fault: IMU counts at +-imu_count_limit ... (None: off)
        """
    @saturate_from.setter
    def saturate_from(self, arg1: float | None) -> None:
        ...
    @property
    def sinusoid(self) -> SinusoidParams:
        """
        kind sinusoid
        """
    @sinusoid.setter
    def sinusoid(self, arg1: SinusoidParams) -> None:
        ...
    @property
    def slots(self) -> int:
        """
        blob records per camera
        """
    @slots.setter
    def slots(self, arg1: int) -> None:
        ...
    @property
    def spurious_rate(self) -> float:
        """
        blobs per camera per frame
        """
    @spurious_rate.setter
    def spurious_rate(self, arg1: float) -> None:
        ...
    @property
    def static(self) -> StaticParams:
        """
        kind static
        """
    @static.setter
    def static(self, arg1: StaticParams) -> None:
        ...
    @property
    def t0_us(self) -> int:
        """
        device clock at the start (near 2**32 forces a wrap)
        """
    @t0_us.setter
    def t0_us(self, arg1: int) -> None:
        ...
class BroadConfig:
    """
    How a BROAD trial becomes a stream (sim/broad.hpp).
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('name', 'seed', 'camera_rate', 'camera_phase', 'readout_delay', 'pixel_noise', 'slots', 'spurious_rate', 'occlusions', 'boot_banner', 't0_us', 'gyro_scale', 'accel_scale', 'gyro_noise', 'accel_noise', 'gyro_bias_walk', 'accel_bias_walk', 'markers', 'baseline_ratio', 'margin', 'min_distance', 'gravity')
    accel_bias_walk: float
    accel_noise: float
    boot_banner: bool
    gyro_bias_walk: float
    gyro_noise: float
    name: str
    seed: int
    slots: int
    spurious_rate: float
    t0_us: int
    @staticmethod
    def from_dict(d: dict) -> BroadConfig:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> BroadConfig:
        ...
    def __deepcopy__(self, memo: dict) -> BroadConfig:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A BroadConfig with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> BroadConfig:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> BroadConfig:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def accel_scale(self) -> float:
        """
        m/s2 per count
        """
    @accel_scale.setter
    def accel_scale(self, arg1: float) -> None:
        ...
    @property
    def baseline_ratio(self) -> float:
        """
        stereo baseline / distance to the motion's centre
        """
    @baseline_ratio.setter
    def baseline_ratio(self, arg1: float) -> None:
        ...
    @property
    def camera_phase(self) -> float:
        """
        s after the first sample
        """
    @camera_phase.setter
    def camera_phase(self, arg1: float) -> None:
        ...
    @property
    def camera_rate(self) -> float:
        """
        Hz
        """
    @camera_rate.setter
    def camera_rate(self, arg1: float) -> None:
        ...
    @property
    def gravity(self) -> float:
        """
        m/s2, along -Up
        """
    @gravity.setter
    def gravity(self, arg1: float) -> None:
        ...
    @property
    def gyro_scale(self) -> float:
        """
        rad/s per count
        """
    @gyro_scale.setter
    def gyro_scale(self, arg1: float) -> None:
        ...
    @property
    def margin(self) -> float:
        """
        image fraction kept free at each border
        """
    @margin.setter
    def margin(self, arg1: float) -> None:
        ...
    @property
    def markers(self) -> list[tuple[float, ...]]:
        """
        B, m; empty: the default rig's three markers
        """
    @markers.setter
    def markers(self, arg1: collections.abc.Sequence[collections.abc.Sequence[float]]) -> None:
        ...
    @property
    def min_distance(self) -> float:
        """
        m
        """
    @min_distance.setter
    def min_distance(self, arg1: float) -> None:
        ...
    @property
    def occlusions(self) -> list[Occlusion]:
        """
        seconds since the first sample
        """
    @occlusions.setter
    def occlusions(self, arg1: list[Occlusion]) -> None:
        ...
    @property
    def pixel_noise(self) -> float:
        """
        px
        """
    @pixel_noise.setter
    def pixel_noise(self, arg1: float) -> None:
        ...
    @property
    def readout_delay(self) -> float:
        """
        s
        """
    @readout_delay.setter
    def readout_delay(self, arg1: float) -> None:
        ...
class ScenarioData:
    """
    A simulated recording (simulate(), broad_to_stream()): the stream, its rig, and the truth beside it.
    """
    fields: typing.ClassVar[tuple] = ('stream', 'rig', 'banner', 't_start', 't', 'p', 'v', 'q', 'accel_bias', 'gyro_bias', 'imu_clean_t', 'imu_clean_gyro', 'imu_clean_accel', 'camera_t', 'camera_p', 'camera_q', 'obs_frame', 'obs_marker', 'obs_camera', 'obs_slot', 'obs_px_true', 'obs_px', 'resolver_t', 'resolver_um', 'rail_origin', 'rail_direction', 'gravity', 'R_C_W', 't_C_W', 'saturated_samples', 't_device', 'device_epoch', 'imu_sent', 'imu_saturated', 'camera_t_device', 'camera_epoch', 'camera_sent', 'reset_index', 'camera_reset_index', 'clock_jump_index', 't_reset', 't_boot')
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __iter__(self) -> collections.abc.Iterator:
        """
        The column names.
        """
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def keys(self) -> list[str]:
        """
        The column names (read access by name: res[name]).
        """
    @property
    def R_C_W(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3, 3)
        """
    @property
    def accel_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) m/s^2 in B
        """
    @property
    def banner(self) -> str:
        """
        the boot banner's text
        """
    @property
    def camera_epoch(self) -> numpy.typing.NDArray[numpy.uint8]:
        """
        (m,) uint8
        """
    @property
    def camera_p(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m, 3) the true pose per camera frame
        """
    @property
    def camera_q(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m, 4)
        """
    @property
    def camera_reset_index(self) -> int:
        """
        first camera frame sent after the reset, -1: none
        """
    @property
    def camera_sent(self) -> numpy.typing.NDArray[numpy.bool]:
        """
        (m,) bool
        """
    @property
    def camera_t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m,) s
        """
    @property
    def camera_t_device(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m,) s
        """
    @property
    def clock_jump_index(self) -> int:
        """
        first IMU sample on the jumped clock, -1: none
        """
    @property
    def device_epoch(self) -> numpy.typing.NDArray[numpy.uint8]:
        """
        (n,) uint8, resets before the sample
        """
    @property
    def gravity(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) m/s^2 in C
        """
    @property
    def gyro_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) rad/s in B
        """
    @property
    def imu_clean_accel(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) m/s^2
        """
    @property
    def imu_clean_gyro(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) rad/s
        """
    @property
    def imu_clean_t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n,) the noiseless IMU, s
        """
    @property
    def imu_saturated(self) -> numpy.typing.NDArray[numpy.bool]:
        """
        (n,) bool
        """
    @property
    def imu_sent(self) -> numpy.typing.NDArray[numpy.bool]:
        """
        (n,) bool
        """
    @property
    def obs_camera(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (k,) camera
        """
    @property
    def obs_frame(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (k,) labelled blobs: camera frame
        """
    @property
    def obs_marker(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (k,) marker, -1: spurious
        """
    @property
    def obs_px(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (k, 2) as sent, px
        """
    @property
    def obs_px_true(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (k, 2) noiseless, px
        """
    @property
    def obs_slot(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (k,) slot, -1: dropped by the slot limit
        """
    @property
    def p(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) m in camera 0's frame C
        """
    @property
    def q(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 4) body -> C, scalar last
        """
    @property
    def rail_direction(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,)
        """
    @property
    def rail_origin(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) m
        """
    @property
    def reset_index(self) -> int:
        """
        first IMU sample sent after the reset, -1: none
        """
    @property
    def resolver_t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (r,) s (rail)
        """
    @property
    def resolver_um(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (r,) int32 µm
        """
    @property
    def rig(self) -> str:
        """
        the rig file's JSON text
        """
    @property
    def saturated_samples(self) -> int:
        """
        IMU samples at the count limit
        """
    @property
    def stream(self) -> bytes:
        """
        the wire-protocol v1 byte stream
        """
    @property
    def t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n,) s, truth at every IMU sample
        """
    @property
    def t_C_W(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) m
        """
    @property
    def t_boot(self) -> float:
        """
        s, NaN: none
        """
    @property
    def t_device(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n,) the device clock, s; NaN: not sent (rebooting)
        """
    @property
    def t_reset(self) -> float:
        """
        s, NaN: none
        """
    @property
    def t_start(self) -> float:
        """
        s
        """
    @property
    def v(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 3) m/s in C
        """
class ToolLabeling:
    """
    A relabeling of the markers that a proper rigid motion nearly maps onto the layout.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('perm', 'residual_m', 'residual_sigma', 'axis', 'angle_rad', 'symmetry', 'ambiguous', 'faces_away')
    @staticmethod
    def from_dict(d: dict) -> ToolLabeling:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> ToolLabeling:
        ...
    def __deepcopy__(self, memo: dict) -> ToolLabeling:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A ToolLabeling with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> ToolLabeling:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> ToolLabeling:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def ambiguous(self) -> bool:
        """
        residual below the noise sigma_X: optically indistinguishable
        """
    @property
    def angle_rad(self) -> float:
        """
        its angle
        """
    @property
    def axis(self) -> tuple[float, ...]:
        """
        rotation axis of that fit (body frame)
        """
    @property
    def faces_away(self) -> bool:
        """
        the rotation turns the LEDs' front away: the facing prior removes it
        """
    @property
    def perm(self) -> list[int]:
        """
        marker i goes to perm[i]
        """
    @property
    def residual_m(self) -> float:
        """
        rms of the best proper rigid fit, m
        """
    @property
    def residual_sigma(self) -> float:
        """
        residual_m / sigma_marker_m
        """
    @property
    def symmetry(self) -> bool:
        """
        an exact symmetry: residual below min(0.5 mm, sigma_X)
        """
class ToolDesignReport:
    """
    The tool-design check of a rig's markers (optical/tool_design.hpp).
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('distance_m', 'pixel_noise', 'n_markers', 'pairs', 'distances_m', 'min_distance_diff_m', 'min_diff_pairs', 'sigma_distance_m', 'distance_ratio', 'sigma_marker_m', 'min_height_m', 'min_area_m2', 'min_height_triple', 'planar', 'front_B', 'labelings', 'symmetry_order', 'ambiguous', 'near_symmetric', 'degenerate', 'warnings')
    @staticmethod
    def from_dict(d: dict) -> ToolDesignReport:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> ToolDesignReport:
        ...
    def __deepcopy__(self, memo: dict) -> ToolDesignReport:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A ToolDesignReport with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> ToolDesignReport:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> ToolDesignReport:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def ambiguous(self) -> bool:
        """
        some relabeling the facing prior keeps fits below the noise sigma_X
        """
    @property
    def degenerate(self) -> bool:
        """
        all markers (nearly) collinear: no pose
        """
    @property
    def distance_m(self) -> float:
        """
        working distance checked
        """
    @property
    def distance_ratio(self) -> float:
        """
        min_distance_diff_m / sigma_distance_m
        """
    @property
    def distances_m(self) -> list[float]:
        """
        |m_i - m_j| per pair
        """
    @property
    def front_B(self) -> tuple[float, ...]:
        """
        facing direction used (zero: none)
        """
    @property
    def labelings(self) -> list[ToolLabeling]:
        """
        relabelings within 3 sigma_X, best fit first
        """
    @property
    def min_area_m2(self) -> float:
        """
        smallest triangle area over marker triples
        """
    @property
    def min_diff_pairs(self) -> tuple[int, ...]:
        """
        the two pairs (indices into pairs)
        """
    @property
    def min_distance_diff_m(self) -> float:
        """
        smallest |d_a - d_b| over two pairs
        """
    @property
    def min_height_m(self) -> float:
        """
        smallest triangle height over marker triples (collinearity)
        """
    @property
    def min_height_triple(self) -> tuple[int, ...]:
        """
        its markers
        """
    @property
    def n_markers(self) -> int:
        ...
    @property
    def near_symmetric(self) -> bool:
        """
        some relabeling fits within 3 sigma_X (not below sigma_X)
        """
    @property
    def pairs(self) -> list[tuple[int, ...]]:
        """
        marker pairs (i, j), i < j
        """
    @property
    def pixel_noise(self) -> float:
        """
        sigma, px
        """
    @property
    def planar(self) -> bool:
        ...
    @property
    def sigma_distance_m(self) -> float:
        """
        expected sigma of a triangulated distance
        """
    @property
    def sigma_marker_m(self) -> float:
        """
        sigma_X of a triangulated marker per coordinate
        """
    @property
    def symmetry_order(self) -> int:
        """
        1 + exact symmetries the facing prior keeps (k-fold: k poses)
        """
    @property
    def warnings(self) -> list[str]:
        """
        human-readable, one line each
        """
class Similarity:
    """
    Umeyama's least-squares similarity dst ~ c R src + t.
    """
    fields: typing.ClassVar[tuple] = ('c', 'R', 't', 'eps2')
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __iter__(self) -> collections.abc.Iterator:
        """
        The column names.
        """
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def keys(self) -> list[str]:
        """
        The column names (read access by name: res[name]).
        """
    @property
    def R(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (d, d) rotation
        """
    @property
    def c(self) -> float:
        """
        scale
        """
    @property
    def eps2(self) -> float:
        """
        Umeyama's epsilon^2: the mean squared residual
        """
    @property
    def t(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (d,) translation
        """
class SensorUnitCalibration:
    """
    The sensor-unit calibration (calibration/sensor_unit.hpp).
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('markers_B', 'markers_M', 'q_MB', 'imu_origin_M', 'imu_origin_sigma_M', 'gyro_bias', 'accel_bias', 'gravity', 'reprojection_rms_px', 'gyro_rms_rad', 'accel_rms', 'rotation_spread_rad', 'frames', 'frames_used', 'rotation_pairs', 'accel_windows', 'message')
    @staticmethod
    def from_dict(d: dict) -> SensorUnitCalibration:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> SensorUnitCalibration:
        ...
    def __deepcopy__(self, memo: dict) -> SensorUnitCalibration:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A SensorUnitCalibration with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> SensorUnitCalibration:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> SensorUnitCalibration:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def accel_bias(self) -> tuple[float, ...]:
        """
        m/s^2
        """
    @property
    def accel_rms(self) -> float:
        """
        residual of the divided differences, m/s
        """
    @property
    def accel_windows(self) -> int:
        ...
    @property
    def frames(self) -> int:
        """
        camera frames in the recording
        """
    @property
    def frames_used(self) -> int:
        """
        identified and used
        """
    @property
    def gravity(self) -> tuple[float, ...]:
        """
        G in camera 0's frame, m/s^2
        """
    @property
    def gyro_bias(self) -> tuple[float, ...]:
        """
        rad/s
        """
    @property
    def gyro_rms_rad(self) -> float:
        """
        residual of the rotation increments
        """
    @property
    def imu_origin_M(self) -> tuple[float, ...]:
        """
        the IMU origin in M, m
        """
    @property
    def imu_origin_sigma_M(self) -> tuple[float, ...]:
        """
        its sigma per axis (optimistic: windows overlap), m
        """
    @property
    def markers_B(self) -> list[tuple[float, ...]]:
        """
        the result: the markers in the IMU body frame, m
        """
    @property
    def markers_M(self) -> list[tuple[float, ...]]:
        """
        the markers in their own frame M (aligned to the nominal ones), m
        """
    @property
    def message(self) -> str:
        """
        a summary for the user
        """
    @property
    def q_MB(self) -> tuple[float, float, float, float]:
        """
        rotation B -> M, x y z w
        """
    @property
    def reprojection_rms_px(self) -> float:
        """
        of the marker model over all frames
        """
    @property
    def rotation_pairs(self) -> int:
        ...
    @property
    def rotation_spread_rad(self) -> tuple[float, ...]:
        """
        rms increment about the principal axes
        """
class GravityEstimate:
    """
    Gravity from a rest (calibration/gravity.hpp).
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('gravity', 'q', 'p', 'mean_accel', 'mean_gyro', 'gyro_std', 'accel_std', 'gyro_limit', 'accel_limit', 'frames_used', 'imu_used', 'duration')
    @staticmethod
    def from_dict(d: dict) -> GravityEstimate:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> GravityEstimate:
        ...
    def __deepcopy__(self, memo: dict) -> GravityEstimate:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A GravityEstimate with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> GravityEstimate:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> GravityEstimate:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def accel_limit(self) -> float:
        """
        the threshold used
        """
    @property
    def accel_std(self) -> float:
        """
        largest per-axis sample std
        """
    @property
    def duration(self) -> float:
        """
        s
        """
    @property
    def frames_used(self) -> int:
        ...
    @property
    def gravity(self) -> tuple[float, ...]:
        """
        G in camera 0's frame, m/s^2
        """
    @property
    def gyro_limit(self) -> float:
        """
        the threshold used
        """
    @property
    def gyro_std(self) -> float:
        """
        largest per-axis sample std
        """
    @property
    def imu_used(self) -> int:
        ...
    @property
    def mean_accel(self) -> tuple[float, ...]:
        """
        m/s^2
        """
    @property
    def mean_gyro(self) -> tuple[float, ...]:
        """
        at rest: the gyro bias, rad/s
        """
    @property
    def p(self) -> tuple[float, ...]:
        """
        mean optical position, m
        """
    @property
    def q(self) -> tuple[float, float, float, float]:
        """
        mean optical attitude, body -> C, x y z w
        """
class GravityBias:
    """
    Gravity and the accelerometer bias from rests in several poses.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('gravity', 'accel_bias', 'gravity_sigma', 'accel_bias_sigma', 'windows', 'poses', 'max_tilt', 'rms_residual', 'chi2_dof')
    @staticmethod
    def from_dict(d: dict) -> GravityBias:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> GravityBias:
        ...
    def __deepcopy__(self, memo: dict) -> GravityBias:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A GravityBias with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> GravityBias:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> GravityBias:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def accel_bias(self) -> tuple[float, ...]:
        """
        accelerometer bias in the IMU frame, m/s^2
        """
    @property
    def accel_bias_sigma(self) -> tuple[float, ...]:
        """
        1 sigma per axis, m/s^2
        """
    @property
    def chi2_dof(self) -> float:
        """
        the residual against the IMU and attitude noise (about 1 when it fits)
        """
    @property
    def gravity(self) -> tuple[float, ...]:
        """
        G in camera 0's frame, m/s^2
        """
    @property
    def gravity_sigma(self) -> tuple[float, ...]:
        """
        1 sigma per axis, m/s^2
        """
    @property
    def max_tilt(self) -> float:
        """
        largest angle between two poses' gravity directions in B, rad
        """
    @property
    def poses(self) -> int:
        """
        distinct attitudes among them
        """
    @property
    def rms_residual(self) -> float:
        """
        of the mean specific forces against the fit, m/s^2
        """
    @property
    def windows(self) -> int:
        """
        still windows used
        """
class PoseStatus(enum.IntEnum):
    """
    Pose status (tracker-cli.md, Pose status): whether a consumer may trust a pose.
    """
    COASTING = ...
    INVALID = ...
    OK = ...
    @classmethod
    def __new__(cls, value):
        ...
    def __format__(self, format_spec):
        ...
class StatusReason(enum.IntFlag):
    """
    Why a pose is not OK: the bits of the reasons column (filter/pose_status.hpp).
    """
    AMBIGUOUS = ...
    CLOCK_JUMP = ...
    COASTING = ...
    COAST_LIMIT = ...
    DEVICE_RESET = ...
    DIVERGED = ...
    INCONSISTENT = ...
    INITIALISING = ...
    LOST = ...
    MISCALIBRATED = ...
    SATURATED = ...
    SHOCK = ...
    UNCERTAIN = ...
    @classmethod
    def __new__(cls, value):
        ...
    def __and__(self, other):
        ...
    def __format__(self, format_spec):
        ...
    def __invert__(self):
        ...
    def __or__(self, other):
        ...
    def __rand__(self, other):
        ...
    def __ror__(self, other):
        ...
    def __rxor__(self, other):
        ...
    def __xor__(self, other):
        ...
class EstimatorKind(enum.Enum):
    """
    The estimators (filter/estimator.hpp).
    """
    INDIRECT = ...
    MEKF = ...
    OPTICAL = ...
    RIEKF = ...
    @classmethod
    def __new__(cls, value):
        ...
class FrameOutcome(enum.IntEnum):
    """
    What a camera frame did to the track (filter/filter_health.hpp).
    """
    APPLIED = ...
    BATCH_REJECTED = ...
    NOT_IDENTIFIED = ...
    NO_ASSOCIATION = ...
    REFUSED = ...
    REINITIALISED = ...
    @classmethod
    def __new__(cls, value):
        ...
    def __format__(self, format_spec):
        ...
class CorrectionSource(enum.IntEnum):
    """
    How a frame's observations were found (filter/filter_health.hpp).
    """
    IDENTIFICATION = ...
    TRACKING = ...
    @classmethod
    def __new__(cls, value):
        ...
    def __format__(self, format_spec):
        ...
class FilterHealth:
    """
    The filter-health log of a replay (filter/filter_health.hpp): one row per camera frame processed while initialised, and one per kept pair of a tracking correction.
    """
    @property
    def ambiguous(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) tracking: pairs dropped as ambiguous
        """
    @property
    def assigned(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) tracking: pairs the assignment made
        """
    @property
    def blobs(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) blobs in the frame
        """
    @property
    def blobs_rejected(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) tracking: blobs not used
        """
    @property
    def dof(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) its degrees of freedom, 2 per kept pair
        """
    @property
    def innovation(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m, 2) y_m - y_hat, px
        """
    @property
    def innovation_camera(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (m,) camera
        """
    @property
    def innovation_cov(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m, 2, 2) S = H P H^T + xi_y^2 I, px^2
        """
    @property
    def innovation_d2(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (m,) nu^T S^-1 nu
        """
    @property
    def innovation_frame(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (m,) row of the pair's frame
        """
    @property
    def innovation_marker(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (m,) marker
        """
    @property
    def kept(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) observations in the correction
        """
    @property
    def near_missed(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) tracking: markers left without a blob while a free blob lies just outside the gate (d² < 400; the NIS window counts them)
        """
    @property
    def nis(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (f,) batch NIS of the kept pairs (NaN without)
        """
    @property
    def nis_removed(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) tracking: pairs the batch NIS test removed
        """
    @property
    def nis_threshold(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (f,) the test's chi2(dof) at batch_prob
        """
    @property
    def outcome(self) -> numpy.typing.NDArray[numpy.uint8]:
        """
        (f,) uint8 FrameOutcome values
        """
    @property
    def predicted(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (f,) tracking: pairs predicted inside the image
        """
    @property
    def source(self) -> numpy.typing.NDArray[numpy.uint8]:
        """
        (f,) uint8 CorrectionSource values
        """
    @property
    def t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (f,) exposure time on the IMU's clock, s
        """
class TrackerOptions:
    """
    The tracker's options (filter/tracker.hpp TrackerOptions); 0 means 'from the rig' where noted.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('filter', 'history_s', 'max_imu_rate_hz', 'max_camera_rate_hz', 'gate_chi2', 'ambiguity_margin', 'batch_prob', 'window_nis_prob', 'scale_test_z', 'scale_test_tau_s', 'noise_tolerance', 'noise_tau_s', 'coast_after_s', 'lost_after_s', 'attitude_veto_s', 'coast_limit_s', 'ok_sigma_p', 'ok_sigma_deg', 'max_imu_gap_s', 'max_track_sigma', 'max_nis_failures', 'diverge_sigma_p', 'diverge_sigma_v', 'rest_duration_s', 'rest_gyro_std', 'rest_accel_std', 'init_sigma_v', 'pixel_noise', 'accel_noise', 'gyro_noise', 'accel_bias_walk', 'gyro_bias_walk', 'calib_time_offset', 'calib_imu_position', 'pose_in_marker_frame', 'shock_jerk', 'shock_hindsight_jerk', 'calib_sigma_time_offset', 'calib_sigma_imu_position', 'max_hypotheses', 'hypothesis_margin', 'hypothesis_window_s')
    @staticmethod
    def from_dict(d: dict) -> TrackerOptions:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> TrackerOptions:
        ...
    def __deepcopy__(self, memo: dict) -> TrackerOptions:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A TrackerOptions with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> TrackerOptions:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> TrackerOptions:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def accel_bias_walk(self) -> float:
        """
        0: the rig's
        """
    @accel_bias_walk.setter
    def accel_bias_walk(self, arg1: float) -> None:
        ...
    @property
    def accel_noise(self) -> float:
        """
        0: the rig's
        """
    @accel_noise.setter
    def accel_noise(self, arg1: float) -> None:
        ...
    @property
    def ambiguity_margin(self) -> float:
        """
        d2 difference below which two arrangements are ambiguous
        """
    @ambiguity_margin.setter
    def ambiguity_margin(self, arg1: float) -> None:
        ...
    @property
    def attitude_veto_s(self) -> float:
        """
        s for which identified poses contradicting the gyro-kept attitude are refused after a loss; 0: off
        """
    @attitude_veto_s.setter
    def attitude_veto_s(self, arg1: float) -> None:
        ...
    @property
    def batch_prob(self) -> float:
        """
        batch NIS test probability
        """
    @batch_prob.setter
    def batch_prob(self, arg1: float) -> None:
        ...
    @property
    def calib_imu_position(self) -> bool:
        """
        estimate the IMU's position to the markers online
        """
    @calib_imu_position.setter
    def calib_imu_position(self, arg1: bool) -> None:
        ...
    @property
    def calib_sigma_imu_position(self) -> float:
        """
        m, prior sigma per axis
        """
    @calib_sigma_imu_position.setter
    def calib_sigma_imu_position(self, arg1: float) -> None:
        ...
    @property
    def calib_sigma_time_offset(self) -> float:
        """
        s, prior sigma
        """
    @calib_sigma_time_offset.setter
    def calib_sigma_time_offset(self, arg1: float) -> None:
        ...
    @property
    def calib_time_offset(self) -> bool:
        """
        estimate the camera time offset online
        """
    @calib_time_offset.setter
    def calib_time_offset(self, arg1: bool) -> None:
        ...
    @property
    def coast_after_s(self) -> float:
        """
        s without a correction before FLAG_COASTING
        """
    @coast_after_s.setter
    def coast_after_s(self, arg1: float) -> None:
        ...
    @property
    def coast_limit_s(self) -> float:
        """
        s IMU-only since the last accepted camera frame before INVALID
        """
    @coast_limit_s.setter
    def coast_limit_s(self, arg1: float) -> None:
        ...
    @property
    def diverge_sigma_p(self) -> float:
        """
        m
        """
    @diverge_sigma_p.setter
    def diverge_sigma_p(self, arg1: float) -> None:
        ...
    @property
    def diverge_sigma_v(self) -> float:
        """
        m/s
        """
    @diverge_sigma_v.setter
    def diverge_sigma_v(self, arg1: float) -> None:
        ...
    @property
    def filter(self) -> EstimatorKind:
        """
        the estimator
        """
    @filter.setter
    def filter(self, arg1: EstimatorKind) -> None:
        ...
    @property
    def gate_chi2(self) -> float:
        """
        per-pair gate, chi2(2) 99.9 %
        """
    @gate_chi2.setter
    def gate_chi2(self, arg1: float) -> None:
        ...
    @property
    def gyro_bias_walk(self) -> float:
        """
        0: the rig's
        """
    @gyro_bias_walk.setter
    def gyro_bias_walk(self, arg1: float) -> None:
        ...
    @property
    def gyro_noise(self) -> float:
        """
        0: the rig's
        """
    @gyro_noise.setter
    def gyro_noise(self, arg1: float) -> None:
        ...
    @property
    def history_s(self) -> float:
        """
        s, how late a CAMERA frame may be (>= the protocol's 0.1 s)
        """
    @history_s.setter
    def history_s(self, arg1: float) -> None:
        ...
    @property
    def hypothesis_margin(self) -> float:
        """
        chi2 by which the selected hypothesis must beat every other
        """
    @hypothesis_margin.setter
    def hypothesis_margin(self, arg1: float) -> None:
        ...
    @property
    def hypothesis_window_s(self) -> float:
        """
        s, forgetting time of the hypotheses' evidence
        """
    @hypothesis_window_s.setter
    def hypothesis_window_s(self, arg1: float) -> None:
        ...
    @property
    def init_sigma_v(self) -> float:
        """
        m/s, prior on v at initialisation
        """
    @init_sigma_v.setter
    def init_sigma_v(self, arg1: float) -> None:
        ...
    @property
    def lost_after_s(self) -> float:
        """
        s without a correction before identifying again
        """
    @lost_after_s.setter
    def lost_after_s(self, arg1: float) -> None:
        ...
    @property
    def max_camera_rate_hz(self) -> float:
        """
        sizes the camera ring; 0: max(200, 2 x the rig's rate)
        """
    @max_camera_rate_hz.setter
    def max_camera_rate_hz(self, arg1: float) -> None:
        ...
    @property
    def max_hypotheses(self) -> int:
        """
        a symmetric tool's k poses run as a bank of k tracks up to this k; 0: off
        """
    @max_hypotheses.setter
    def max_hypotheses(self, arg1: int) -> None:
        ...
    @property
    def max_imu_gap_s(self) -> float:
        """
        s, an IMU clock jump beyond this holds the pose, re-initialises
        """
    @max_imu_gap_s.setter
    def max_imu_gap_s(self, arg1: float) -> None:
        ...
    @property
    def max_imu_rate_hz(self) -> float:
        """
        sizes the history ring; 0: max(1000, 2 x the rig's rate)
        """
    @max_imu_rate_hz.setter
    def max_imu_rate_hz(self, arg1: float) -> None:
        ...
    @property
    def max_nis_failures(self) -> int:
        """
        consecutive batch-NIS failures that make a divergence
        """
    @max_nis_failures.setter
    def max_nis_failures(self, arg1: int) -> None:
        ...
    @property
    def max_track_sigma(self) -> float:
        """
        m, position sigma above which association is not trusted
        """
    @max_track_sigma.setter
    def max_track_sigma(self, arg1: float) -> None:
        ...
    @property
    def noise_tau_s(self) -> float:
        """
        s, the memory of the measured blob noise
        """
    @noise_tau_s.setter
    def noise_tau_s(self, arg1: float) -> None:
        ...
    @property
    def noise_tolerance(self) -> float:
        """
        factor by which the blobs may be noisier than the rig's pixel_noise: the filter runs with the noise the innovations show, up to this (filter/blob_noise.hpp); 1: the rig's figure as it is
        """
    @noise_tolerance.setter
    def noise_tolerance(self, arg1: float) -> None:
        ...
    @property
    def ok_sigma_deg(self) -> float:
        """
        deg, attitude sigma above which a pose is not verified
        """
    @ok_sigma_deg.setter
    def ok_sigma_deg(self, arg1: float) -> None:
        ...
    @property
    def ok_sigma_p(self) -> float:
        """
        m, position sigma (largest axis) above which a pose is not verified
        """
    @ok_sigma_p.setter
    def ok_sigma_p(self, arg1: float) -> None:
        ...
    @property
    def pixel_noise(self) -> float:
        """
        px; 0: the rig's
        """
    @pixel_noise.setter
    def pixel_noise(self, arg1: float) -> None:
        ...
    @property
    def pose_in_marker_frame(self) -> bool:
        """
        poses of the rig's marker frame, not the IMU's own
        """
    @pose_in_marker_frame.setter
    def pose_in_marker_frame(self, arg1: bool) -> None:
        ...
    @property
    def rest_accel_std(self) -> float:
        """
        m/s2 per axis; 0: max(3 accel_noise sqrt(rate), 0.05)
        """
    @rest_accel_std.setter
    def rest_accel_std(self, arg1: float) -> None:
        ...
    @property
    def rest_duration_s(self) -> float:
        """
        s of rest needed at the start when the rig has no gravity
        """
    @rest_duration_s.setter
    def rest_duration_s(self, arg1: float) -> None:
        ...
    @property
    def rest_gyro_std(self) -> float:
        """
        rad/s per axis; 0: max(3 gyro_noise sqrt(rate), 0.005)
        """
    @rest_gyro_std.setter
    def rest_gyro_std(self, arg1: float) -> None:
        ...
    @property
    def scale_test_tau_s(self) -> float:
        """
        s, the long memory of the tool's scale test (its short one: a tenth)
        """
    @scale_test_tau_s.setter
    def scale_test_tau_s(self, arg1: float) -> None:
        ...
    @property
    def scale_test_z(self) -> float:
        """
        z-score of the tool's scale against the rig above which (and a depth error above ok_sigma_p) poses are INVALID, miscalibrated; 0: off
        """
    @scale_test_z.setter
    def scale_test_z(self, arg1: float) -> None:
        ...
    @property
    def shock_hindsight_jerk(self) -> float:
        """
        m/s3, an unexplained frame takes the fastest change of the last max_nis_failures camera periods above this for a shock; 0: off
        """
    @shock_hindsight_jerk.setter
    def shock_hindsight_jerk(self, arg1: float) -> None:
        ...
    @property
    def shock_jerk(self) -> float:
        """
        m/s3, a change of the specific force faster than this is a shock; 0: off
        """
    @shock_jerk.setter
    def shock_jerk(self, arg1: float) -> None:
        ...
    @property
    def window_nis_prob(self) -> float:
        """
        NIS test over the last 10 tracking corrections together (failed: INVALID, inconsistent); 0: off
        """
    @window_nis_prob.setter
    def window_nis_prob(self, arg1: float) -> None:
        ...
class TrackerStats:
    """
    The tracker's counters (filter/tracker.hpp TrackerStats), read-only.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('imu', 'camera', 'resolver', 'text', 'other', 'imu_out_of_order', 'imu_invalid', 'poses', 'corrections', 'observations_used', 'blobs_rejected', 'ambiguous', 'nis_removed', 'ambiguities_identified', 'attitude_vetoes', 'batches_rejected', 'camera_late', 'camera_too_old', 'camera_pending', 'camera_overflow', 'camera_no_markers', 'camera_reapplied', 'identifications', 'init_attempts', 'reinitialisations', 'reinit_unexplained', 'reacquisitions', 'divergences', 'status_ok', 'status_coasting', 'status_invalid', 'clock_jumps', 'device_resets', 'imu_saturated', 'imu_shocks', 'shocks_in_hindsight', 'id_fail_cameras', 'id_fail_markers', 'id_fail_ambiguous', 'id_fail_geometry', 'id_fail_residual', 'hypothesis_banks', 'hypothesis_decisions', 'hypothesis_decision_s', 'coasting_samples', 'lost_samples', 'rewinds', 'repropagated_samples', 'init_time', 'gravity_estimated', 'gravity_in_rig', 'gravity', 'calib_time_offset', 'calib_imu_position', 'pose_in_marker_frame', 'rig_time_offset', 'calibration', 'calibration_sigma', 'tool_scale', 'tool_scale_sigma', 'tool_scale_depth', 'scale_mismatches', 'blob_noise_px', 'blob_noise_used_px', 'nis_sum', 'nis_dof', 'mean_nis_per_dof', 'summary')
    @staticmethod
    def from_dict(d: dict) -> TrackerStats:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> TrackerStats:
        ...
    def __deepcopy__(self, memo: dict) -> TrackerStats:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A TrackerStats with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> TrackerStats:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> TrackerStats:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def ambiguities_identified(self) -> int:
        """
        frames whose pairs were all ambiguous, labelled by the identification
        """
    @property
    def ambiguous(self) -> int:
        """
        pairs dropped as ambiguous
        """
    @property
    def attitude_vetoes(self) -> int:
        """
        identified poses refused after a loss: their attitude contradicted the gyro's
        """
    @property
    def batches_rejected(self) -> int:
        """
        camera frames whose batch failed the NIS test
        """
    @property
    def blob_noise_px(self) -> float:
        """
        px, the blobs' noise the converged tracking frames show (filter/blob_noise.hpp); NaN: none yet
        """
    @property
    def blob_noise_used_px(self) -> float:
        """
        px, the figure the filter ran with last (the rig's pixel_noise up to noise_tolerance times it)
        """
    @property
    def blobs_rejected(self) -> int:
        """
        blobs not associated while tracking
        """
    @property
    def calib_imu_position(self) -> bool:
        """
        the IMU-position calibration ran
        """
    @property
    def calib_time_offset(self) -> bool:
        """
        the time-offset calibration ran
        """
    @property
    def calibration(self) -> tuple[float, ...]:
        """
        newest online calibration [time offset s, marker offset x y z m]
        """
    @property
    def calibration_sigma(self) -> tuple[float, ...]:
        """
        its standard deviations
        """
    @property
    def camera(self) -> int:
        """
        CAMERA frames
        """
    @property
    def camera_late(self) -> int:
        """
        arrived after a newer IMU frame: rewound, re-propagated
        """
    @property
    def camera_no_markers(self) -> int:
        """
        frames that gave no correction while initialised
        """
    @property
    def camera_overflow(self) -> int:
        """
        dropped because the camera ring was full
        """
    @property
    def camera_pending(self) -> int:
        """
        ahead of the IMU: waited for it
        """
    @property
    def camera_reapplied(self) -> int:
        """
        frames re-applied during a re-propagation
        """
    @property
    def camera_too_old(self) -> int:
        """
        older than the history: dropped
        """
    @property
    def clock_jumps(self) -> int:
        """
        forward IMU clock jumps beyond max_imu_gap_s
        """
    @property
    def coasting_samples(self) -> int:
        """
        poses output with FLAG_COASTING
        """
    @property
    def corrections(self) -> int:
        """
        camera corrections applied
        """
    @property
    def device_resets(self) -> int:
        """
        device resets seen
        """
    @property
    def divergences(self) -> int:
        ...
    @property
    def gravity(self) -> tuple[float, ...]:
        """
        G in C used by the filter, m/s2
        """
    @property
    def gravity_estimated(self) -> bool:
        """
        gravity was estimated at rest
        """
    @property
    def gravity_in_rig(self) -> bool:
        """
        the rig gives gravity (else it is estimated at rest)
        """
    @property
    def hypothesis_banks(self) -> int:
        """
        banks of pose hypotheses started (symmetric tool)
        """
    @property
    def hypothesis_decision_s(self) -> float:
        """
        s from the last decided bank's start to its decision
        """
    @property
    def hypothesis_decisions(self) -> int:
        """
        ... decided by the innovations
        """
    @property
    def id_fail_ambiguous(self) -> int:
        """
        ... several labelings fit equally well
        """
    @property
    def id_fail_cameras(self) -> int:
        """
        identification failed: markers in fewer than two cameras
        """
    @property
    def id_fail_geometry(self) -> int:
        """
        ... no labeling matched the rig's markers
        """
    @property
    def id_fail_markers(self) -> int:
        """
        ... fewer than three markers seen by two cameras
        """
    @property
    def id_fail_residual(self) -> int:
        """
        ... the best labeling's residuals exceeded the gate
        """
    @property
    def identifications(self) -> int:
        """
        successful identifications
        """
    @property
    def imu(self) -> int:
        """
        IMU frames
        """
    @property
    def imu_invalid(self) -> int:
        """
        non-finite IMU values: dropped
        """
    @property
    def imu_out_of_order(self) -> int:
        """
        IMU frames not newer than the last one: dropped
        """
    @property
    def imu_saturated(self) -> int:
        """
        IMU samples with a count at the sensor's range
        """
    @property
    def imu_shocks(self) -> int:
        """
        IMU samples flagged as a shock (shock_jerk)
        """
    @property
    def init_attempts(self) -> int:
        """
        frames tried for the initialisation
        """
    @property
    def init_time(self) -> float:
        """
        device time of the first initialisation (NaN: none)
        """
    @property
    def lost_samples(self) -> int:
        """
        poses output with FLAG_LOST
        """
    @property
    def mean_nis_per_dof(self) -> float:
        """
        nis_sum / nis_dof (NaN without corrections)
        """
    @property
    def nis_dof(self) -> int:
        """
        sum of their degrees of freedom
        """
    @property
    def nis_removed(self) -> int:
        """
        pairs removed by the batch NIS test
        """
    @property
    def nis_sum(self) -> float:
        """
        sum of the batch NIS of the applied corrections
        """
    @property
    def observations_used(self) -> int:
        """
        (marker, camera) observations in them
        """
    @property
    def other(self) -> int:
        """
        frames of other types
        """
    @property
    def pose_in_marker_frame(self) -> bool:
        """
        poses are of the rig's marker frame
        """
    @property
    def poses(self) -> int:
        """
        estimates output
        """
    @property
    def reacquisitions(self) -> int:
        """
        lost track regained by a correction
        """
    @property
    def reinit_unexplained(self) -> int:
        """
        ... at once: no blob in a gate, the tool identified elsewhere
        """
    @property
    def reinitialisations(self) -> int:
        ...
    @property
    def repropagated_samples(self) -> int:
        ...
    @property
    def resolver(self) -> int:
        """
        RESOLVER frames
        """
    @property
    def rewinds(self) -> int:
        """
        history rewinds
        """
    @property
    def rig_time_offset(self) -> float:
        """
        the rig's camera.time_offset, s
        """
    @property
    def scale_mismatches(self) -> int:
        """
        times the scale test started to fail (miscalibrated)
        """
    @property
    def shocks_in_hindsight(self) -> int:
        """
        of them, flagged when a frame was unexplained (shock_hindsight_jerk)
        """
    @property
    def status_coasting(self) -> int:
        """
        poses COASTING
        """
    @property
    def status_invalid(self) -> int:
        """
        poses INVALID
        """
    @property
    def status_ok(self) -> int:
        """
        poses OK
        """
    @property
    def summary(self) -> str:
        """
        one line for a log
        """
    @property
    def text(self) -> int:
        """
        TEXT frames
        """
    @property
    def tool_scale(self) -> float:
        """
        the tool's scale in the images against the rig, a fraction (filter/marker_scale.hpp); NaN: not tested
        """
    @property
    def tool_scale_depth(self) -> float:
        """
        m, the depth error it means at the tool's distance
        """
    @property
    def tool_scale_sigma(self) -> float:
        """
        its standard deviation
        """
class ReplayStats:
    """
    replay()'s statistics: decoder, tracker, filter, gravity.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('decoder', 'tracker', 'filter', 'gravity')
    @staticmethod
    def from_dict(d: dict) -> ReplayStats:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> ReplayStats:
        ...
    def __deepcopy__(self, memo: dict) -> ReplayStats:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A ReplayStats with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> ReplayStats:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> ReplayStats:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def decoder(self) -> DecoderStats:
        """
        the decoder's counters
        """
    @property
    def filter(self) -> str:
        """
        the estimator's name (riekf, mekf, indirect, optical)
        """
    @property
    def gravity(self) -> tuple[float, ...]:
        """
        G in C, m/s2
        """
    @property
    def tracker(self) -> TrackerStats:
        """
        the tracker's counters
        """
class AssociationColumns:
    """
    The associations a replay used (record_associations): one row each.
    """
    fields: typing.ClassVar[tuple] = ('t', 'marker', 'camera', 'px', 'source')
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __iter__(self) -> collections.abc.Iterator:
        """
        The column names.
        """
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def keys(self) -> list[str]:
        """
        The column names (read access by name: res[name]).
        """
    @property
    def camera(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (a,) int32
        """
    @property
    def marker(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (a,) int32
        """
    @property
    def px(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (a, 2) the blob, px
        """
    @property
    def source(self) -> numpy.typing.NDArray[numpy.int32]:
        """
        (a,) int32 CorrectionSource values
        """
    @property
    def t(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (a,) the exposure on the IMU's clock (the stamp less the time offsets), s
        """
class FinalState:
    """
    The estimator after the last frame of a replay (late frames folded in).
    """
    fields: typing.ClassVar[tuple] = ('t', 'p', 'q', 'v', 'accel_bias', 'gyro_bias', 'cov_diag')
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __iter__(self) -> collections.abc.Iterator:
        """
        The column names.
        """
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def keys(self) -> list[str]:
        """
        The column names (read access by name: res[name]).
        """
    @property
    def accel_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) m/s^2
        """
    @property
    def cov_diag(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (15,) the diagonal of the error covariance
        """
    @property
    def gyro_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) rad/s
        """
    @property
    def p(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) m
        """
    @property
    def q(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (4,) x, y, z, w
        """
    @property
    def t(self) -> float:
        """
        s
        """
    @property
    def v(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3,) m/s
        """
class ReplayColumns:
    """
    The result of replay(): numpy arrays with one row per pose, the final state and stats.
    """
    @property
    def accel(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def accel_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def associations(self) -> AssociationColumns | None:
        ...
    @property
    def calibration(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 4) online calibration [time offset s, marker offset x y z m] per pose; (0, 4) when off
        """
    @property
    def calibration_sigma(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 4) their standard deviations
        """
    @property
    def cov(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 15, 15) full covariance with record_covariance, else (0, 15, 15)
        """
    @property
    def cov_diag(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def final(self) -> FinalState | None:
        ...
    @property
    def flags(self) -> numpy.typing.NDArray[numpy.uint32]:
        ...
    @property
    def gyro_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def health(self) -> FilterHealth | None:
        """
        a FilterHealth with record_health, else None
        """
    @property
    def p(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def q(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def reasons(self) -> numpy.typing.NDArray[numpy.uint32]:
        """
        (n,) uint32, StatusReason bits
        """
    @property
    def resolver_t(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def resolver_um(self) -> numpy.typing.NDArray[numpy.int32]:
        ...
    @property
    def stats(self) -> ReplayStats:
        """
        a ReplayStats
        """
    @property
    def status(self) -> numpy.typing.NDArray[numpy.uint8]:
        """
        (n,) uint8, PoseStatus values
        """
    @property
    def t(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def v(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def w_body(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def warnings(self) -> list[str]:
        """
        the tracker's one-line warnings, in order (oitrack-rt prints them on stderr)
        """
class Rejection:
    """
    An image or view a calibration left out, and why.
    """
    __hash__: typing.ClassVar[None]  # type: ignore[assignment]
    fields: typing.ClassVar[tuple] = ('view', 'reason')
    @staticmethod
    def from_dict(d: dict) -> Rejection:
        """
        The record from a dict of its fields (nested records as dicts); unknown keys raise ValueError.
        """
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __copy__(self) -> Rejection:
        ...
    def __deepcopy__(self, memo: dict) -> Rejection:
        ...
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __init__(self, *args, **kwargs) -> None:
        """
        A Rejection with the defaults, the given fields (positional in the order of `fields`, or by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def __repr__(self) -> str:
        ...
    def copy(self) -> Rejection:
        """
        A copy.
        """
    def keys(self) -> list[str]:
        """
        The field names (read access by name: rec[name]).
        """
    def replace(self, **kwargs) -> Rejection:
        """
        A copy with the given fields (by name) replaced; an unknown name or a bad value raises ValueError.
        """
    def to_dict(self) -> dict:
        """
        The fields as a dict of plain Python values (lists, numbers, strings).
        """
    @property
    def image(self) -> str:
        """
        Same as view.
        """
    @property
    def reason(self) -> str:
        """
        a sentence
        """
    @property
    def view(self) -> str:
        """
        the image path or point-list view id
        """
class Chessboard:
    """
    find_chessboard()'s result.
    """
    fields: typing.ClassVar[tuple] = ('image', 'found', 'reason', 'width', 'height', 'corners')
    def __contains__(self, arg0: typing.Any) -> bool:
        ...
    def __getitem__(self, arg0: str) -> typing.Any:
        ...
    def __iter__(self) -> collections.abc.Iterator:
        """
        The column names.
        """
    def __len__(self) -> int:
        ...
    def __repr__(self) -> str:
        ...
    def keys(self) -> list[str]:
        """
        The column names (read access by name: res[name]).
        """
    @property
    def corners(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (n, 2) refined corners, px, OpenCV's order (empty when not found)
        """
    @property
    def found(self) -> bool:
        ...
    @property
    def height(self) -> int:
        """
        image height, px
        """
    @property
    def image(self) -> str:
        """
        the path
        """
    @property
    def reason(self) -> str:
        """
        why not found (empty when found)
        """
    @property
    def width(self) -> int:
        """
        image width, px
        """
def broad_to_stream(gyro: typing.Any, acc: typing.Any, opt_pos: typing.Any, opt_quat: typing.Any, rate: typing.SupportsFloat | typing.SupportsIndex, config: BroadConfig | dict[str, typing.Any] = ..., t: typing.Any = None, movement: typing.Any = None) -> ScenarioData:
    """
    Turn a BROAD trial into a stream (sim/broad.hpp); returns a ScenarioData as simulate() does.
    
    gyro (n,3) rad/s and acc (n,3) m/s² in the IMU body frame, opt_pos (n,3) ENU metres (NaN
    rows: lost), opt_quat (n,4) body→ENU **scalar last (x, y, z, w)**, rate in Hz; optional t
    (n,) seconds and movement (n,) bools (the rest before the movement gives the bias
    estimates). config keys: name, seed, camera_rate, camera_phase, readout_delay,
    pixel_noise, slots, spurious_rate, occlusions, boot_banner, t0_us, gyro_scale,
    accel_scale, gyro_noise, accel_noise, gyro_bias_walk, accel_bias_walk, markers,
    baseline_ratio, margin, min_distance, gravity.
    """
def calibrate_mono_images(images: collections.abc.Sequence[str], board: tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex], square: typing.SupportsFloat | typing.SupportsIndex, flags: typing.SupportsInt | typing.SupportsIndex = 0, name: str = 'camera') -> str:
    """
    Mono calibration from chessboard images (board = (cols, rows) inner corners, square in metres, flags cv::CALIB_*). Returns JSON text {camera: {name, width, height, K, dist}, calibration: {rms, per_view, rejected, flags, ...}}.
    """
def calibrate_points(csv: str, target: str, camera: str = '', size: tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex] = (1024, 768), flags: typing.SupportsInt | typing.SupportsIndex = 0, name: str = 'camera') -> str:
    """
    Mono calibration from a point list (CSV view,camera,point,x,y) and a planar target (file or 'x,y;x,y;...'). camera: which camera of the list ('' = its only one). Returns the same JSON as calibrate_mono_images.
    """
def calibrate_points_stereo(csv: str, target: str, cam0: str = '0', cam1: str = '1', size0: tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex] = (1024, 768), size1: tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex] = (1024, 768), flags: typing.SupportsInt | typing.SupportsIndex = 0, refine: bool = False, names: tuple[str, str] = ('cam0', 'cam1'), base_rig: str = '', where: str = 'rig') -> str:
    """
    Stereo calibration from a point list: cameras cam0 (the reference) and cam1 of the list. Returns the rig file's JSON text as calibrate_stereo_images does.
    """
def calibrate_sensor_unit(rig_json: str, data: typing.Any, t0: typing.SupportsFloat | typing.SupportsIndex = ..., t1: typing.SupportsFloat | typing.SupportsIndex = ..., min_rotation_rad: typing.SupportsFloat | typing.SupportsIndex = 0.0, min_frames: typing.SupportsInt | typing.SupportsIndex = 0) -> SensorUnitCalibration:
    """
    Sensor-unit calibration from a wire-stream recording with varied rotations: the markers in the IMU body frame (markers_B), the biases and gravity, and the residuals. t0/t1 limit the recording (device s). Raises ValueError with what to record instead when the motion does not determine them.
    """
def calibrate_stereo_images(cam0: collections.abc.Sequence[str], cam1: collections.abc.Sequence[str], board: tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex], square: typing.SupportsFloat | typing.SupportsIndex, flags: typing.SupportsInt | typing.SupportsIndex = 0, refine: bool = False, names: tuple[str, str] = ('cam0', 'cam1'), base_rig: str = '', where: str = 'rig') -> str:
    """
    Stereo calibration from chessboard image pairs, camera 0 (the reference) = cam0. Each camera alone, then stereoCalibrate with CALIB_FIX_INTRINSIC (refine=True: intrinsics refined too). Returns the rig file's JSON text: base_rig's keys with cameras / stereo / calibration replaced and missing required keys defaulted.
    """
def calibration_flags() -> dict:
    """
    OpenCV's CALIB_* flags by name (without the prefix): {name: bit}.
    """
def camera_project(rig_json: str, camera: typing.SupportsInt | typing.SupportsIndex, points: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 3]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]"]:
    """
    Project (n,3) points given in camera 0's frame into camera `camera` (pixels, NaN behind it).
    """
def check_tool_design(rig_json: str, distance_m: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> ToolDesignReport:
    """
    Tool-design check of the rig's markers at distance_m (<= 0: where the camera axes cross, else 1.5 m): distances, collinearity, symmetries and near-symmetric relabelings against the triangulation noise, and warnings (optical/tool_design.hpp).
    """
def crc16(data: typing.Any, crc: typing.SupportsInt | typing.SupportsIndex = 65535) -> int:
    """
    CRC-16/CCITT-FALSE of data; pass a previous result as crc to continue. crc16(b'123456789') == 0x29B1.
    """
def decode(data: typing.Any, n_cameras: typing.SupportsInt | typing.SupportsIndex) -> DecodedStream:
    """
    Decode a wire-protocol byte stream (wire-protocol.md) for a rig with n_cameras cameras into a DecodedStream.
    """
def encode_frame(type: typing.SupportsInt | typing.SupportsIndex, seq: typing.SupportsInt | typing.SupportsIndex, t_us: typing.SupportsInt | typing.SupportsIndex, payload: typing.Any) -> bytes:
    """
    One wire-protocol frame (io/wire_encoder.hpp, the firmware's encoder): sync, type, length, seq, t_us, payload, CRC-16/CCITT-FALSE. Used by the device emulator.
    """
def estimate_gravity(rig_json: str, data: typing.Any, t0: typing.SupportsFloat | typing.SupportsIndex = ..., t1: typing.SupportsFloat | typing.SupportsIndex = ..., accel_bias: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"] = ...) -> GravityEstimate:
    """
    Gravity in camera 0's frame from a recording of the sensor unit at rest (t0/t1 select the rest period, device s): a GravityEstimate. Raises ValueError when the unit was not at rest.
    """
def estimate_gravity_and_bias(rig_json: str, recordings: collections.abc.Sequence[typing.Any], t0: typing.SupportsFloat | typing.SupportsIndex = ..., t1: typing.SupportsFloat | typing.SupportsIndex = ...) -> GravityBias:
    """
    Gravity in camera 0's frame and the accelerometer bias from rests at several attitudes, in one or more recordings (each cut into 1 s windows; the still ones are the rests). With rests in one pose only, returns just the counts (poses <= 1: the bias cannot be separated); raises ValueError when several poses do not determine the bias, saying which to add.
    """
def estimation_errors(kind: EstimatorKind, est_p: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], est_v: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], est_q: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], est_ba: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], est_bw: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], truth_p: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], truth_v: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], truth_q: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], truth_ba: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], truth_bw: typing.Annotated[numpy.typing.ArrayLike, numpy.float64]) -> numpy.typing.NDArray[numpy.float64]:
    """
    The estimation errors (n, 15) = [e_p, e_v, e_q, e_a, e_w] of n estimated states against n true ones, in the error definition of the estimator `kind` (filter/estimation_error.hpp: the estimators' own). Quaternions scalar last.
    """
def estimator_name(kind: EstimatorKind) -> str:
    """
    The estimator's name as the command lines take it (riekf, mekf, indirect, optical).
    """
def find_chessboard(path: str, board: tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]) -> Chessboard:
    """
    Find a chessboard of board = (cols, rows) inner corners in an image: a Chessboard. Raises OSError for an unreadable image.
    """
def format_tum(t: typing.Any, p: typing.Any, q: typing.Any) -> str:
    """
    The TUM lines (no header) write_tum and oitrack-rt write for these poses, as one string.
    """
def pair_images(cam0: collections.abc.Sequence[str], cam1: collections.abc.Sequence[str]) -> tuple[list[tuple[str, str]], list[Rejection], bool]:
    """
    Pair camera 0's images with camera 1's, by the number in the file names or else by sorted order: (pairs, rejected (a list of Rejection), by_number).
    """
def read_target(target: str) -> numpy.typing.NDArray[numpy.float64]:
    """
    The planar target's points (n, 3), metres, from a target file or 'x,y;x,y;...', checked as calibrate_points checks them.
    """
def read_tum(path: typing.Any) -> tuple:
    """
    Read a TUM trajectory file. Returns (t (n,), p (n, 3), q (n, 4) unit quaternions, scalar last). Raises OSError naming the file and line on a malformed line.
    """
def replay(rig_json: str, data: typing.Any, options: TrackerOptions = ..., record_associations: bool = False, record_health: bool = False, record_covariance: bool = False) -> ReplayColumns:
    """
    Replay a wire-protocol stream (bytes-like) through the tracker.
    
    rig_json: the rig file's JSON text. options: a TrackerOptions (its filter: the estimator). Returns a
    ReplayColumns whose attributes are numpy arrays, one row per IMU sample after initialisation (exactly the poses
    oitrack-rt prints): t, p (n,3), q (n,4, x y z w, w >= 0), v, accel_bias, gyro_bias,
    w_body, accel (n,3), cov_diag (n,15), flags (n,), status (n,) uint8 PoseStatus,
    reasons (n,) uint32 StatusReason bits; resolver_t, resolver_um; with
    record_associations the (marker, camera, px) pairs used in corrections; with
    record_health a FilterHealth (per camera frame: outcome, counts, batch NIS; per
    kept pair: innovation, S); with record_covariance cov (n,15,15); final:
    the estimator after the last frame (late frames folded in) or None; stats
    (a ReplayStats: decoder, tracker, filter, gravity); and warnings, the tracker's
    one-line warnings (no pose, no OK pose and why). The GIL is released while it runs.
    """
def rig_validate(text: str, where: str = 'rig') -> str:
    """
    Parse and validate a rig file's JSON text (rig-file.md); returns the normalised JSON. Raises ValueError naming the key.
    """
def scan_frames(data: typing.Any) -> list[tuple[int, int, int, int, int]]:
    """
    The CRC-valid frames of a whole byte stream, in order, whatever their type or payload (io/frame_scan.hpp, the decoder's framing): a list of (start, end, type, seq, t_us), data[start:end] being the frame.
    """
def sim_default_rig(imu_rate: typing.SupportsFloat | typing.SupportsIndex = 250.0, camera_rate: typing.SupportsFloat | typing.SupportsIndex = 25.0) -> str:
    """
    The simulator's default rig (two Wiimote-like cameras, ADIS16355) as rig-file JSON text.
    """
def simulate(config: ScenarioConfig | dict[str, typing.Any] = ...) -> ScenarioData:
    """
    Simulate a scenario (sim/scenario.hpp) and return a ScenarioData:
    
    stream (bytes, wire protocol v1), rig (rig-file JSON text), banner, t_start;
    truth at every IMU sample: t (n,), p, v (n,3) in camera 0's frame, q (n,4) body→C
    **scalar last**, accel_bias, gyro_bias (n,3) in B; imu_clean_t/gyro/accel (noiseless
    IMU, physical units); camera_t, camera_p, camera_q (true pose per camera frame);
    labelled blobs obs_frame, obs_marker (-1: spurious), obs_camera, obs_slot (-1: dropped
    by the slot limit), obs_px_true (noiseless), obs_px (as sent); resolver_t, resolver_um
    (rail); rail_origin, rail_direction, gravity, R_C_W, t_C_W, saturated_samples.
    The device clock (t and camera_t are one continuous physical timeline; the device's
    own clock differs from it only with clock faults): t_device (n,) s, NaN for samples not
    sent (device rebooting); device_epoch (n,) uint8, resets before the sample; imu_sent,
    imu_saturated (n,) bool; camera_t_device, camera_epoch, camera_sent per camera frame;
    reset_index (first IMU sample sent after the reset, -1: none), camera_reset_index,
    clock_jump_index (first IMU sample on the jumped clock, -1: none), t_reset, t_boot (NaN:
    none).
    
    config keys (all optional): kind (static|rail|sinusoid|handheld), duration, seed,
    imu_rate, camera_rate, camera_phase, readout_delay (s, <= 0.1), gyro_noise, accel_noise,
    gyro_bias_walk, accel_bias_walk, pixel_noise, accel_bias, gyro_bias (initial, B),
    occlusions ([{t0, t1, markers, cameras}], masks as index lists, int bit masks or "all"),
    spurious_rate, slots, resolver_rate, gravity_in_rig, gravity, boot_banner, t0_us,
    imu_count_limit, faults (seconds since the start; see sim/scenario.hpp): device_reset_at,
    reset_gap (0.2), reset_t0_us (0), reset_banner (true), clock_jump_at, clock_jump_by,
    saturate_from, saturate_duration, blackout_from, blackout_duration; an imperfect unit:
    camera_stamp_offset (s, CAMERA stamps - exposure, |.| <= 0.05), rig_marker_offset ([x, y, z] m,
    the rig's markers - the true ones); rig (JSON text or dict), and per-kind dicts static {p, q}, rail {...},
    sinusoid {...}, handheld {...}. Unknown keys or bad values raise ValueError.
    """
def triangulate_dlt(P: collections.abc.Sequence[typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 4]"]], x: collections.abc.Sequence[typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 1]"]]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
    """
    Linear (DLT) triangulation of one point from projection matrices P (list of 3x4) and its image points x (list of 2): the 3D point (NaN when the geometry is degenerate).
    """
def typical_working_distance(rig_json: str) -> float:
    """
    Where the optical axes of cameras 0 and 1 pass closest (0.3-10 m), else 1.5 m.
    """
def umeyama(src: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], dst: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], with_scale: bool = True) -> Similarity:
    """
    Umeyama's least-squares similarity dst ~ c R src + t of the columns of src and dst (d x n, via Eigen::umeyama): a Similarity.
    """
def write_tum(path: typing.Any, t: typing.Any, p: typing.Any, q: typing.Any, comment: str = '') -> None:
    """
    Write a TUM trajectory file: t (n,) s, p (n, 3) m, q (n, 4) scalar last (normalised, written with qw >= 0). comment goes into the '#' header.
    """
FLAG_BATCH_REJECTED: int = 128
FLAG_COASTING: int = 1
FLAG_CORRECTED: int = 16
FLAG_DIVERGED: int = 64
FLAG_JUST_INITIALISED: int = 2
FLAG_LATE_CORRECTION: int = 32
FLAG_LOST: int = 8
FLAG_REINITIALISED: int = 4
__version__: str = '0.1.0'
