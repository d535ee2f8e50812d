"""What the lost scans and intervals say: the dominant reason, how many, and what fixes it.

The pipeline counts every rejection by its reason (``Calibrator.all_counts``). When most of
the input is lost, "keep driving" is the wrong advice if the cause is the stamps, the frames
or the clock: no amount of driving fixes those. :func:`explain_losses` turns the counts into
sentences that name the cause, and says whether more driving would help.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

#: Lost scans (or intervals) above this fraction of the scans received make the losses worth
#: explaining in the final message [-].
LOSS_FRACTION = 0.3

#: Count name → what fixes it. Reasons not listed are named with their count only.
_FIXES: dict[str, str] = {
    'scan_odometry_gap': 'odometry messages farther apart than odometry.max_gap: a slow or '
                         'dropping odometry publisher (raise odometry.max_gap to above its '
                         'period), or odometry stamps that jump',
    'interval_odometry_gap': 'keyframe intervals over gaps in the odometry: a slow or '
                             'dropping odometry publisher, or stamps that jump',
    'scan_odometry_too_slow': 'odometry slower than odometry.max_period: its wheel speeds '
                              'change too much between messages to be interpolated (publish '
                              'odometry at 4 Hz or faster)',
    'scan_odometry_untimed': 'odometry stamps that are not the times of its readings (stamped '
                             'on receipt, or by a logger): stamp the odometry at its source, or '
                             'pair each scan with its odometry',
    'scan_odometry_timeout': 'odometry never covered these scans within odometry.max_wait: '
                             'the odometry stops, or its stamps lag the scans\' (another clock?)',
    'scan_older_than_odometry': 'scans older than the odometry kept (odometry.buffer): the '
                                'laser stamps lag the odometry\'s by more than that',
    'scan_ahead_of_odometry': 'scans stamped far ahead of the odometry: another clock',
    'scan_stamp_negative': 'scans stamped before 1970 (negative header.stamp seconds): the '
                           'driver\'s clock or its stamp conversion is broken',
    'keyframe_queue_full': 'keyframes dropped because the scan matcher fell behind: a slower '
                           'scan rate or fewer beams (or a faster machine)',
    'icp_degenerate_geometry': 'scan matches refused as degenerate (corridors, open space): '
                               'drive where walls run in more than one direction',
    'icp_too_few_correspondences': 'scan matches with too little overlap: drive slower, or '
                                   'take keyframes closer together (keyframes.*)',
}
#: The stamp problems of each stream, by count name: back, jump back, far ahead, jump ahead.
_STAMP_COUNTS = {stream: tuple(f'{stream}_{k}' for k in ('time_backwards', 'time_jump',
                                                         'time_far_ahead', 'time_jump_forward'))
                 for stream in ('odometry', 'scan')}
#: Losses that more driving does not fix (stamps, clocks, publishers, the machine).
_NOT_DRIVING = {'scan_odometry_gap', 'scan_odometry_too_slow', 'scan_odometry_untimed',
                'interval_odometry_gap', 'scan_odometry_timeout', 'scan_older_than_odometry',
                'scan_ahead_of_odometry', 'keyframe_queue_full', 'scan_stamp_negative'}
#: Count names that are not losses of scans or intervals (a scan on a new angle grid is
#: matched all the same).
_NOT_LOSSES = ('samples_', 'beams_', 'interval_chain_mismatch', 'scan_grid_changed',
               'scan_beam_count_changed')


@dataclass(frozen=True)
class LossReport:
    """``sentences``: the dominant losses with their causes, most frequent first (empty when
    little was lost); ``driving_helps``: False when the dominant loss is one that more
    driving does not fix."""

    sentences: tuple[str, ...]
    driving_helps: bool = True

    def summary(self) -> str:
        return '; '.join(self.sentences)


def explain_losses(counts: Mapping[str, int], *, scans_received: int) -> LossReport:
    """The losses in ``counts`` (rejections by reason) against the ``scans_received``."""
    losses = {k: v for k, v in counts.items()
              if v and k.startswith(('scan_', 'interval_', 'icp_', 'keyframe_'))
              and not k.startswith(_NOT_LOSSES) and k not in _STAMP_COUNTS['scan']}
    lost = sum(losses.values())
    if scans_received <= 0 or lost < LOSS_FRACTION * scans_received:
        return LossReport(())
    ranked = sorted(losses.items(), key=lambda kv: -kv[1])
    clocks, leaps = _stamp_sentences(counts)
    # Stamps that go back are the cause of what follows: named first. Leaps ahead alone are
    # no evidence of another clock (a pause, a standstill): named after the losses.
    sentences = [clocks] if clocks else []
    for reason, n in ranked[:2]:
        fix = _FIXES.get(reason, '')
        sentences.append(f'{n} of {scans_received} scans lost as {reason}'
                         + (f': {fix}' if fix else ''))
    if leaps:
        sentences.append(leaps)
    return LossReport(tuple(sentences), driving_helps=ranked[0][0] not in _NOT_DRIVING)


def _stamp_sentences(counts: Mapping[str, int]) -> tuple[str, str]:
    """('odometry stamps go back N times and jump M times ...' with the likely cause, for
    the streams whose stamps go back; 'scan stamps leap far ahead ...' for those that leap
    ahead), each '' when there is none."""
    back, ahead = [], []
    for stream, names in _STAMP_COUNTS.items():
        n_back, n_jump, n_ahead, n_forward = (counts.get(k, 0) for k in names)
        if n_back or n_jump:
            back.append(f'{stream} stamps go back {n_back} times and jump to a new timeline '
                        f'{n_jump} times')
        if n_ahead or n_forward:
            ahead.append(f'{stream} stamps leap far ahead {n_ahead} times and jump forward to a '
                         f'new timeline {n_forward} times')
    clocks = '' if not back else (
        ' and '.join(back) + ': stamped on receipt by a logger, or several clocks? Stamp at '
        'the source (the driver\'s own clock), or record with one clock; no amount of driving '
        'fixes the stamps')
    leaps = '' if not ahead else (' and '.join(ahead) + ' (a clock step, or a pause of the '
                                  'recording while the robot moved)')
    return clocks, leaps
