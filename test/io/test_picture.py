"""The calibration report picture: trajectories, chain breaks, rendering, file output, CLI."""
from __future__ import annotations

import ast
import dataclasses
import importlib
import json
import unicodedata

import cv2
import numpy as np
import pytest
from repo import ROOT
from sim_feed import feed
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from odom_laser_calib.cli.report import nominal_values
from odom_laser_calib.core import se2
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.likelihood import predict_laser_motion
from odom_laser_calib.core.observability import ADVICE
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.core.time_offset import TimeOffsetEstimate
from odom_laser_calib.io import picture
from odom_laser_calib.io.picture import draw as picture_draw
from odom_laser_calib.io.picture import histograms, table
from odom_laser_calib.io.atomic import OutputPathError
from odom_laser_calib.io.samples_file import read_samples, write_samples
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import generate

DRIVE_S = 60.0
#: Fewest pixels of exactly a plot colour for that element to count as drawn.
MIN_COLOUR_PIXELS = 150
#: The calibrated odometry must end at most this fraction of the nominal one's distance
#: from the laser's end point (simulator: nominal 50/50/300 mm vs. true 48.5/51/331 mm).
AFTER_TO_BEFORE_MAX_RATIO = 0.2
#: ... and within this fraction of the laser's path length of it.
AFTER_END_MAX_FRACTION_OF_PATH = 0.03
#: Sequential composition and the vectorised one agree to this [m, rad].
POSE_TOL = 1e-9
#: Each plot colour and the panel where it must appear.
PLOT_COLOURS = {'laser': (picture.LASER_COLOR, [picture.TRAJECTORY_PANEL]),
                'before': (picture.BEFORE_COLOR, [picture.TRAJECTORY_PANEL]),
                'after': (picture.AFTER_COLOR, [picture.TRAJECTORY_PANEL]),
                'inlier histogram': (picture.HIST_INLIER_COLOR, picture.HISTOGRAM_PANELS),
                'outlier histogram': (picture.HIST_OUTLIER_COLOR, picture.HISTOGRAM_PANELS)}


@pytest.fixture(scope='module')
def sim_chain():
    """A chain of samples from the simulated drive through the node's pipeline."""
    stream = generate(DRIVE_S, SimConfig(seed=3))
    configs = build_configs({'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                             'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
                             'worker.queue_size': 10_000})
    calibrator = Calibrator(configs, threaded=False)
    try:
        feed(calibrator, stream)
        items = calibrator.samples(wait=False)
    finally:
        calibrator.stop()
    samples = MotionSamples.pack(items)
    return {'samples': samples, 'items': items, 'result': calibrate(samples),
            'nominal': dict(stream.nominal), 'truth': dict(stream.truth)}


def _nominal_kwargs(chain):
    return {'nominal_wheel_radius_m': chain['nominal']['wheel_radius'],
            'nominal_wheel_base_m': chain['nominal']['wheel_base']}


def _colour_pixels(img: np.ndarray, bgr: tuple[int, int, int],
                   box: tuple[int, int, int, int] | None = None) -> int:
    if box is not None:
        img = img[box[1]:box[3] + 1, box[0]:box[2] + 1]
    return int(np.all(img == np.array(bgr, dtype=np.uint8), axis=-1).sum())


def _reference_chain(motions: np.ndarray) -> np.ndarray:
    poses = [np.zeros(3)]
    for s in motions:
        poses.append(se2.compose(poses[-1], s))
    out = np.array(poses)
    out[:, 2] = se2.wrap_angle(out[:, 2])
    return out


def _with_start_ns(samples: MotionSamples, start_ns: np.ndarray | None) -> MotionSamples:
    return dataclasses.replace(samples, start_ns=start_ns)


# -- trajectories ----------------------------------------------------------------------------

def test_the_simulated_drive_is_one_chain(sim_chain):
    samples = sim_chain['samples']
    assert len(samples) >= 60 and samples.start_ns is not None
    np.testing.assert_array_equal(picture.chain_segment_starts(samples), [0])


def test_chain_poses_compose_the_motions_in_order(sim_chain):
    motions = sim_chain['samples'].laser_motion
    got = picture.chain_poses(motions)
    want = _reference_chain(motions)
    assert got.shape == (len(motions) + 1, 3)
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=POSE_TOL)
    np.testing.assert_allclose(se2.wrap_angle(got[:, 2] - want[:, 2]), 0.0, atol=POSE_TOL)


def test_calibrated_odometry_ends_closer_to_the_laser_than_the_nominal(sim_chain):
    samples, result = sim_chain['samples'], sim_chain['result']
    traj = picture.trajectories(samples, result, **_nominal_kwargs(sim_chain))
    laser = np.concatenate(traj.laser)
    for segments in (traj.laser, traj.before, traj.after):
        np.testing.assert_allclose(segments[0][0], 0.0, atol=POSE_TOL)  # first sample's frame
        assert sum(s.shape[0] - 1 for s in segments) == len(samples)
    end = picture.Trajectories.end(traj.laser)[:2]
    d_before = np.linalg.norm(picture.Trajectories.end(traj.before)[:2] - end)
    d_after = np.linalg.norm(picture.Trajectories.end(traj.after)[:2] - end)
    path_m = np.sum(np.linalg.norm(np.diff(laser[:, :2], axis=0), axis=1))
    assert d_after < AFTER_TO_BEFORE_MAX_RATIO * d_before, (d_after, d_before)
    assert d_after < AFTER_END_MAX_FRACTION_OF_PATH * path_m, (d_after, path_m)
    # The laser's trajectory is the scan-matching motions composed in order.
    np.testing.assert_allclose(laser[:, :2], _reference_chain(samples.laser_motion)[:, :2],
                               atol=POSE_TOL)


def test_outlier_intervals_are_bridged_with_the_laser_motion(sim_chain):
    samples, result = sim_chain['samples'], sim_chain['result']
    assert not result.inlier_mask.all(), 'the simulated drive has wheel-slip outliers'
    bridged = picture.trajectories(samples, result, **_nominal_kwargs(sim_chain))
    raw = picture.trajectories(samples, result, bridge_outliers=False,
                               **_nominal_kwargs(sim_chain))
    k = int(np.flatnonzero(~result.inlier_mask)[0])
    laser_step = se2.between(bridged.laser[0][k], bridged.laser[0][k + 1])
    np.testing.assert_allclose(se2.between(bridged.after[0][k], bridged.after[0][k + 1]),
                               laser_step, atol=POSE_TOL)
    assert not np.allclose(se2.between(raw.after[0][k], raw.after[0][k + 1]), laser_step,
                           atol=1e-4)


def test_a_break_in_the_chain_starts_a_new_segment_from_the_current_pose(sim_chain):
    samples, result = sim_chain['samples'], sim_chain['result']
    n, cut = len(samples), 40
    start = samples.start_ns.copy()
    start[cut:] += 5_000_000_000                       # a 5 s gap before sample `cut`
    start[cut + 10:] += picture.CHAIN_TOLERANCE_NS // 2  # jitter within the tolerance
    broken = _with_start_ns(samples, start)
    np.testing.assert_array_equal(picture.chain_segment_starts(broken), [0, cut])
    traj = picture.trajectories(broken, result, **_nominal_kwargs(sim_chain))
    whole = picture.trajectories(samples, result, **_nominal_kwargs(sim_chain))
    assert traj.n_breaks == 1
    for segments, unbroken in ((traj.laser, whole.laser), (traj.before, whole.before),
                               (traj.after, whole.after)):
        assert [s.shape[0] for s in segments] == [cut + 1, n - cut + 1]
        np.testing.assert_allclose(segments[1][0], segments[0][-1])  # continues from there
        np.testing.assert_allclose(np.concatenate([segments[0], segments[1][1:]]),
                                   unbroken[0])
    img = picture.render_report(broken, result, **_nominal_kwargs(sim_chain))
    assert _colour_pixels(img, picture.BREAK_COLOR, picture.TRAJECTORY_PANEL) > 0


def test_samples_without_stamps_are_one_chain(sim_chain):
    reference = _with_start_ns(sim_chain['samples'], None)
    np.testing.assert_array_equal(picture.chain_segment_starts(reference), [0])
    traj = picture.trajectories(reference, sim_chain['result'], **_nominal_kwargs(sim_chain))
    assert len(traj.laser) == 1 and traj.laser[0].shape[0] == len(reference) + 1


def test_every_sample_of_the_solver_generator_is_its_own_chain():
    # sim_samples stamps its independent intervals 1 s apart, each shorter than that.
    d = draw(np.random.default_rng(5), 50)
    np.testing.assert_array_equal(picture.chain_segment_starts(d.samples), np.arange(50))


# -- the picture -----------------------------------------------------------------------------

def _check_picture(img: np.ndarray) -> None:
    width, height = picture.IMAGE_SIZE
    assert img.shape == (height, width, 3) and img.dtype == np.uint8
    for name, (bgr, boxes) in PLOT_COLOURS.items():
        for box in boxes:
            assert _colour_pixels(img, bgr, box) >= MIN_COLOUR_PIXELS, (name, box)
    background = _colour_pixels(img, picture.BACKGROUND)
    assert 0.5 * img.shape[0] * img.shape[1] < background < 0.97 * img.shape[0] * img.shape[1]


def test_report_of_the_simulated_drive_is_written_with_every_plot_colour(sim_chain, tmp_path):
    img = picture.render_report(sim_chain['samples'], sim_chain['result'],
                                truth=sim_chain['truth'], title='simulated drive',
                                **_nominal_kwargs(sim_chain))
    _check_picture(img)
    path = picture.write_report(tmp_path / 'calibration.png', img)
    assert path == tmp_path / 'calibration.png'
    np.testing.assert_array_equal(cv2.imread(str(path)), img)  # PNG is lossless
    assert [p.name for p in tmp_path.iterdir()] == ['calibration.png']  # no temporary left


def test_report_of_independent_samples_with_outliers(tmp_path):
    d = draw(np.random.default_rng(11), 400, outlier_fraction=0.05)
    result = calibrate(d.samples)
    assert (~result.inlier_mask & d.outlier).sum() > 0
    img = picture.render_report(d.samples, result, nominal_wheel_radius_m=0.05,
                                nominal_wheel_base_m=0.3, truth=TRUE_PARAMS)
    _check_picture(img)


def test_write_report_replaces_an_existing_file(sim_chain, tmp_path):
    target = tmp_path / 'out' / 'report.png'
    target.parent.mkdir()
    target.write_bytes(b'old')
    img = picture.render_report(sim_chain['samples'], sim_chain['result'],
                                **_nominal_kwargs(sim_chain))
    picture.write_report(target, img)
    assert cv2.imread(str(target)).shape == img.shape


def test_write_report_into_an_unwritable_place_raises_output_path_error(tmp_path):
    blocker = tmp_path / 'not_a_directory'
    blocker.write_text('a file')
    img = np.full((10, 10, 3), 255, np.uint8)
    with pytest.raises(OutputPathError, match='not_a_directory'):
        picture.write_report(blocker / 'calibration.png', img)
    with pytest.raises(OutputPathError, match=r'\.png'):
        picture.write_report(tmp_path / 'calibration.nosuchformat', img)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['not_a_directory']


def test_render_report_rejects_a_result_for_other_samples(sim_chain):
    fewer = sim_chain['samples'].subset(np.arange(20))
    with pytest.raises(ValueError, match='20 samples'):
        picture.render_report(fewer, sim_chain['result'], **_nominal_kwargs(sim_chain))


# -- the command line ------------------------------------------------------------------------

@pytest.fixture
def sample_file(sim_chain, tmp_path):
    meta = {'nominal': sim_chain['nominal'], 'truth': sim_chain['truth']}
    return write_samples(tmp_path / 'run' / 'samples.jsonl', sim_chain['items'], meta=meta)


def test_report_verb_writes_the_picture(sample_file, tmp_path, capsys):
    out = tmp_path / 'pictures' / 'report.png'
    assert main(['report', str(sample_file), '--output', str(out),
                 '--outlier-iterations', '3', '--outlier-fraction', '0.03']) == EXIT_OK
    assert capsys.readouterr().out.strip() == str(out)
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (picture.IMAGE_SIZE[1], picture.IMAGE_SIZE[0], 3)
    _check_picture(img)


def test_report_verb_writes_next_to_the_samples_by_default(sample_file, capsys):
    assert main(['report', str(sample_file)]) == EXIT_OK
    expected = sample_file.parent / 'calibration.png'
    assert capsys.readouterr().out.strip() == str(expected)
    assert cv2.imread(str(expected)) is not None


def test_report_verb_names_the_missing_nominal_values(sim_chain, tmp_path, capsys):
    path = write_samples(tmp_path / 'bare.jsonl', sim_chain['items'], meta={})
    out = tmp_path / 'x.png'
    assert main(['report', str(path), '--output', str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert 'bare.jsonl' in err and '--nominal-wheel-radius' in err and \
        '--nominal-wheel-base' in err
    assert not out.exists()
    assert main(['report', str(path), '--output', str(out),
                 '--nominal-wheel-radius', '0.05']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert '--nominal-wheel-base' in err and '--nominal-wheel-radius' not in err
    assert main(['report', str(path), '--output', str(out), '--nominal-wheel-radius', '0.05',
                 '--nominal-wheel-base', '0.3']) == EXIT_OK
    assert cv2.imread(str(out)) is not None


def test_report_verb_options_override_the_file_nominal(sample_file, tmp_path, capsys):
    _, meta = read_samples(sample_file)
    radius, base = meta['nominal']['wheel_radius'], meta['nominal']['wheel_base']
    assert nominal_values(meta, wheel_radius_m=None, wheel_base_m=None, source='f') == \
        (radius, base)
    assert nominal_values(meta, wheel_radius_m=None, wheel_base_m=0.25, source='f') == \
        (radius, 0.25)
    default, override = tmp_path / 'default.png', tmp_path / 'override.png'
    assert main(['report', str(sample_file), '--output', str(default)]) == EXIT_OK
    assert main(['report', str(sample_file), '--output', str(override),
                 '--nominal-wheel-base', '0.25']) == EXIT_OK
    a, b = cv2.imread(str(default)), cv2.imread(str(override))
    # The 'before' odometry changes (and the table's 'before' column), the residuals do not.
    panel = picture.TRAJECTORY_PANEL
    assert _colour_pixels(a, picture.BEFORE_COLOR, panel) != \
        _colour_pixels(b, picture.BEFORE_COLOR, panel)
    x0, y0, x1, y1 = picture.HISTOGRAM_PANELS[0][0], 0, picture.IMAGE_SIZE[0], \
        picture.HISTOGRAM_PANELS[-1][3]
    np.testing.assert_array_equal(a[y0:y1, x0:x1], b[y0:y1, x0:x1])


def test_report_verb_reports_an_unwritable_output(sample_file, tmp_path, capsys):
    blocker = tmp_path / 'blocker'
    blocker.write_text('a file')
    assert main(['report', str(sample_file), '--output',
                 str(blocker / 'calibration.png')]) == EXIT_BAD_INPUT
    assert 'blocker' in capsys.readouterr().err


def test_report_verb_on_a_reference_format_file(tmp_path, capsys):
    d = draw(np.random.default_rng(4), 120, max_sub_steps=1)
    records = [{'T': float(s.duration_s), 'phi_l': float(s.wheel_steps[0, 0] / s.duration_s),
                'phi_r': float(s.wheel_steps[0, 1] / s.duration_s),
                'sm': s.laser_motion.tolist()} for s in d.samples.to_list()]
    path = tmp_path / 'reference.jsonl'
    path.write_text(''.join(json.dumps(r) + '\n' for r in records))
    samples, _ = read_samples(path)
    assert samples.start_ns is None
    out = tmp_path / 'ref.png'
    assert main(['report', str(path), '--output', str(out), '--nominal-wheel-radius', '0.05',
                 '--nominal-wheel-base', '0.3']) == EXIT_OK
    assert cv2.imread(str(out)).shape[:2] == (picture.IMAGE_SIZE[1], picture.IMAGE_SIZE[0])


# -- text: every character drawn, nothing cut at an edge or dropped ---------------------------

#: A time offset of the issue (negative, with σ) [s], and its note when not determined.
OFFSET_S, OFFSET_STD_S = -0.16175, 0.00302
OFFSET_NOTE = ('the time offset varies along the drive: -158.2, -163.0, -161.1, -164.6 ms in 4 '
               'blocks over 12 min (χ² 31.4, 3 dof): a drifting clock or stamps that lag more '
               'at times; σ is widened to cover it; set the driver to stamp at capture, or '
               'sync the clocks')
#: A title longer than the picture is wide, with characters beyond ASCII.
LONG_TITLE = 'Calibration report: ' + 'drive_of_the_rover_in_the_atrium_−_δ_σ_' * 6 + '.jsonl'
#: The modules that draw text, each through its own name for draw.put_text (the package's
#: ``trajectories`` is the function: the module is had by its full name).
TEXT_MODULES = (picture, histograms, table,
                importlib.import_module('odom_laser_calib.io.picture.trajectories'))
#: Ink of a rendered glyph may differ from the reference by this [px] (antialiasing).
INK_TOL_PX = 1


@dataclasses.dataclass(frozen=True)
class DrawnText:
    text: str
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 [px] in the image drawn into
    image_wh: tuple[int, int]


def _spy_put_text(monkeypatch) -> list[DrawnText]:
    """Record every put_text call of the picture: its text and the box it covers."""
    drawn: list[DrawnText] = []
    real = picture_draw.put_text

    def spy(img, text, org, **kw):
        w, h = real(img, text, org, **kw)
        x, y = org
        x -= {'right': w, 'center': w / 2}.get(kw.get('align', 'left'), 0)
        y += {'middle': h / 2, 'top': h}.get(kw.get('valign', 'baseline'), 0)
        drawn.append(DrawnText(text, (x, y - h, x + w, y), (img.shape[1], img.shape[0])))
        return w, h

    for module in TEXT_MODULES:
        monkeypatch.setattr(module, 'put_text', spy)
    return drawn


def _spy_cv2_put_text(monkeypatch) -> list[str]:
    """Record the strings that reach cv2.putText (which draws any byte beyond ASCII as '?')."""
    strings: list[str] = []
    real = cv2.putText

    def spy(img, text, *args, **kw):
        strings.append(text)
        return real(img, text, *args, **kw)

    monkeypatch.setattr(cv2, 'putText', spy)
    return strings


def _with_offset_and_advice(result, note: str = OFFSET_NOTE):
    offset = TimeOffsetEstimate(OFFSET_S, OFFSET_STD_S, estimated=True, determined=False,
                                note=note)
    observability = dataclasses.replace(result.observability, advice=tuple(ADVICE.values()),
                                        weak_parameters=('wheel_base', 'laser_x'))
    return dataclasses.replace(result, time_offset=offset, observability=observability)


def _render_worst_text(sim_chain) -> np.ndarray:
    return picture.render_report(sim_chain['samples'], _with_offset_and_advice(sim_chain['result']),
                                 truth=sim_chain['truth'], title=LONG_TITLE,
                                 **_nominal_kwargs(sim_chain))


def test_no_character_reaches_opencv_as_a_question_mark(sim_chain, monkeypatch):
    strings = _spy_cv2_put_text(monkeypatch)
    _render_worst_text(sim_chain)
    text = ''.join(strings)
    assert '?' not in text
    assert {c for c in text if not ' ' <= c <= '~'} == set()
    assert any('161.75' in s for s in strings) and any('3.02 ms' in s for s in strings)


def _ink(img: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(np.any(img < 200, axis=-1))
    return int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())


def _render_one(text: str, scale: float = 2.0) -> np.ndarray:
    img = np.full((120, 240, 3), 255, np.uint8)
    picture_draw.put_text(img, text, (20, 80), scale=scale)
    return img


def test_minus_and_plus_minus_are_drawn_as_their_glyphs():
    """Hershey's '-' is a true minus (the width of '+', at its bar): '−' inks the same pixels;
    '±' is a '+' as wide over a bar on the baseline, not '??'."""
    minus, hyphen = _ink(_render_one('−')), _ink(_render_one('-'))
    np.testing.assert_allclose(minus, hyphen, atol=INK_TOL_PX)
    plus, plus_minus = _ink(_render_one('+')), _ink(_render_one('±'))
    assert abs(plus_minus[0] - plus[0]) <= INK_TOL_PX and abs(plus_minus[2] - plus[2]) <= INK_TOL_PX
    assert abs(plus_minus[3] - plus[3]) <= INK_TOL_PX + 1  # down to the baseline
    assert picture_draw.text_width('−5 ± 1', 0.5) == picture_draw.text_width('-5 + 1', 0.5)


def test_every_drawn_line_lies_within_the_image_it_is_drawn_into(sim_chain, monkeypatch):
    drawn = _spy_put_text(monkeypatch)
    _render_worst_text(sim_chain)
    d = draw(np.random.default_rng(11), 400, outlier_fraction=0.05)
    picture.render_report(d.samples, _with_offset_and_advice(calibrate(d.samples)),
                          nominal_wheel_radius_m=0.05, nominal_wheel_base_m=0.3,
                          truth=TRUE_PARAMS, title=LONG_TITLE)
    outside = [t for t in drawn if t.box[0] < 0 or t.box[1] < 0 or t.box[2] > t.image_wh[0]
               or t.box[3] > t.image_wh[1]]
    assert len(drawn) > 200
    assert not outside, [(t.text[:40], t.box, t.image_wh) for t in outside]


def test_the_lines_below_the_table_are_all_drawn(sim_chain, monkeypatch):
    """The time offset with its longest note and the full observability advice: every word is
    drawn, within the table panel (before, the lines beyond the panel were dropped)."""
    drawn = _spy_put_text(monkeypatch)
    result = _with_offset_and_advice(sim_chain['result'])
    picture.render_report(sim_chain['samples'], result, **_nominal_kwargs(sim_chain))
    x0, y0, x1, y1 = picture.TABLE_PANEL
    inside = [t for t in drawn if t.box[0] >= x0 and t.box[2] <= x1 and t.box[1] >= y0
              and t.box[3] <= y1]
    words = {w.strip('();,:') for w in ' '.join(t.text for t in inside).split()}
    for sentence in (f'{OFFSET_S * 1e3:+.2f}', OFFSET_NOTE, ' '.join(ADVICE.values())):
        missing = [w for w in sentence.split() if w.strip('();,:') not in words]
        assert not missing, missing


def _backward_straight_drive(n: int) -> MotionSamples:
    """n intervals straight backwards: the laser path runs from its start to the left, so the
    start point (and its label) is at the right edge of the plot."""
    steps = [MotionSample.constant_speed(duration_s=0.1, left_rad_s=-8.0, right_rad_s=-8.0,
                                         laser_motion=np.zeros(3)) for _ in range(n)]
    packed = MotionSamples.pack(steps)
    return dataclasses.replace(packed, laser_motion=predict_laser_motion(TRUE_PARAMS, packed))


def test_the_start_label_stays_inside_the_trajectory_panel(monkeypatch):
    d = draw(np.random.default_rng(2), 40)
    samples = _backward_straight_drive(40)
    drawn = _spy_put_text(monkeypatch)
    picture.render_report(samples, calibrate(d.samples), nominal_wheel_radius_m=0.05,
                          nominal_wheel_base_m=0.3)
    start = [t for t in drawn if t.text == 'start']
    assert start and all(0 <= t.box[0] and t.box[2] <= t.image_wh[0] for t in start), \
        [(t.box, t.image_wh) for t in start]


def _package_string_characters() -> set[str]:
    """Characters beyond ASCII in the package's string literals (docstrings left out): what
    its messages and notes, which the picture may draw, can hold."""
    chars: set[str] = set()
    for path in (ROOT / 'odom_laser_calib').rglob('*.py'):
        tree = ast.parse(path.read_text())
        docs = {id(node.body[0].value) for node in ast.walk(tree)
                if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                     ast.AsyncFunctionDef)) and ast.get_docstring(node)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and \
                    id(node) not in docs:
                chars.update(c for c in node.value if not ' ' <= c <= '~' and not c.isspace()
                             and not unicodedata.category(c).startswith('C'))  # not controls
    return chars


def test_every_character_of_the_package_strings_has_a_drawing():
    glyphs = importlib.import_module('odom_laser_calib.io.picture.glyphs')
    chars = _package_string_characters()
    assert {'−', '±', 'σ', 'χ', '²'} <= chars  # the scan sees them
    missing = sorted(c for c in chars if c not in glyphs.GLYPHS and not glyphs.ascii_letter(c))
    assert not missing, f'add these to io/picture/glyphs.py: {missing}'
    for char in sorted(chars):  # each draws ink, and none of it as '?'
        assert _ink(_render_one(char))[2] > 0, char


def test_wrap_breaks_a_word_wider_than_the_line():
    width_px, scale = 120, 0.5
    lines = picture_draw.wrap('short ' + 'x' * 60 + ' end', width_px, scale)
    assert ''.join(lines).replace(' ', '') == 'short' + 'x' * 60 + 'end'
    assert all(picture_draw.text_width(line, scale) <= width_px for line in lines)


# -- the Gaussian over the histograms ---------------------------------------------------------

#: Histogram test: values spread uniformly over ±UNIFORM_HALF_SIGMAS σ, so the Gaussian of σ
#: peaks far above the flat bars.
UNIFORM_HALF_SIGMAS = 3.0
HIST_BOX = picture_draw.Box(40, 30, 640, 230)


def _curve_pixels(img: np.ndarray, box: picture_draw.Box) -> np.ndarray:
    """Mask of the Gaussian's pixels inside ``box``'s axes: grey and dark (the curve's colour
    antialiased), the axis lines left out."""
    inner = img[box.y0 - 3:box.y1 - 1, box.x0 + 2:box.x1 + 1].astype(int)
    grey = (np.ptp(inner, axis=-1) < 40) & (inner.max(axis=-1) < 170)
    return grey


def test_the_gaussian_peak_is_within_the_histogram_axes():
    sigma, n = 2.0, 600
    values = np.linspace(-UNIFORM_HALF_SIGMAS * sigma, UNIFORM_HALF_SIGMAS * sigma, n)
    inlier = np.ones(n, bool)
    img = np.full((300, 700, 3), 255, np.uint8)
    histograms.draw_histogram(img, HIST_BOX, values, inlier, label='x', unit='mm',
                              noise_std=sigma)
    curve = _curve_pixels(img, HIST_BOX)
    rows = np.flatnonzero(curve.any(axis=1)) + HIST_BOX.y0 - 3
    assert rows.size > 0
    top = int(rows.min())
    # Not clipped flat at the top of the axis: the apex is below it and narrow.
    assert top > HIST_BOX.y0 + 2, (top, HIST_BOX.y0)
    apex_width = int(curve[top - (HIST_BOX.y0 - 3)].sum())
    assert apex_width < 0.05 * HIST_BOX.w, apex_width


def test_the_histogram_y_range_includes_the_gaussian_peak():
    sigma, n = 2.0, 600
    values = np.linspace(-UNIFORM_HALF_SIGMAS * sigma, UNIFORM_HALF_SIGMAS * sigma, n)
    axes = histograms.histogram_axes(values, np.ones(n, bool), sigma)
    bin_w = axes.edges[1] - axes.edges[0]
    peak = n * bin_w / (np.sqrt(2 * np.pi) * sigma)
    assert axes.peak == pytest.approx(peak, rel=1e-12)
    assert peak > 2 * (axes.counts_in + axes.counts_out).max()  # the case of the issue
    assert axes.y_max >= peak
