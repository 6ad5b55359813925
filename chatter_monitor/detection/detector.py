"""The chatter indicator and its decisions (no ROS).

Indicator
---------
Every quarter segment the detector estimates the spectrum of the latest
window (Welch: ``segments`` Kaiser segments of ``segment_revolutions`` spindle
revolutions each, 50 % overlap), masks the spindle-harmonic comb
(:mod:`.spectrum`: runout at every multiple of the spindle frequency, tooth
passing at every S-th, widened for the speed's spread during the window and
for leakage) and estimates the local noise floor from the median of the
free bins.  The short analysis, while the speed holds still, listens in a second spectrum
of the same window with the harmonics removed from each segment first
(``harmonic_removal``, on by default; :mod:`.harmonics`: the spindle frequency refined
from the segment's strongest harmonics, every harmonic's least-squares fit subtracted, a
comb that claims only what the fit left of each).  The masked comb claims 3-4 bins
around every harmonic, present or absent (the Kaiser window's main lobe), so chatter
closer than that waited for the fine analysis; with the harmonics removed it is heard in
the short window: 20/45 latency cases in target instead of 16, the largest 365 ms
instead of 599 (README).  Around a strong line (fitted power ``STRONG_LINE_DB`` over the
floor) the masked comb's claim stays, and a window whose fit visibly failed listens in
the masked spectrum.  The fine analysis always listens in the masked spectrum: over its
4x longer segments the cut's own drift -- an arc ramping at a corner turns harmonic k's
phase by k x the exit angle, a shift of k x 0.125 Hz for 45 deg/s -- leaves what no fit
at k f takes (29 false alarms in 148 engagement changes while it listened there too).
The **indicator** is the strongest free line inside the
listening bands (the map's predicted chatter frequencies +-``band_fraction``,
:mod:`.listening`; the whole band without a map): its power over the noise
in ``reference_bandwidth_hz`` (25 Hz), in dB -- the peak over the per-bin
floor less 10 log10(T x reference_bandwidth_hz) for segments of T seconds.
Its frequency (parabolic interpolation) is the measured chatter frequency.

Why a reference bandwidth rather than the per-bin floor: a line (and the
noise-excited response of a stable, lightly damped mode narrower than a bin,
which looks like one) stands 10 log10(T) higher over the per-bin floor the
longer the segment, so a fixed per-bin threshold is stricter at high speed
(40 ms segments) than at low speed (16 revolutions: 126 ms at 800 rad/s).
Per bin, the benchmark's stable cuts reached 17.5 dB at 800 rad/s and gave
2 false alarms in 40 minutes at a 15 dB threshold, against at most 11 dB
above 1900 rad/s; per 25 Hz they stay at or below 13.6 dB at every speed.

The fine resolution: a second analysis with ``long_factor`` x longer
segments (only while the speed is steady: the readings' means over the two
halves of its window within ``speed_tolerance``, their spread within 2.5 x that --
a ripple about a constant speed is steady, a ramp is not) separates chatter that lies closer
to a spindle harmonic than the short window resolves.  The same reference
bandwidth makes its indicator comparable with the short one (it counts
10 log10(long_factor) dB less per bin: at full per-bin value it gave ~7
false alarms a minute on stable 40 dB-SNR cuts).

Why this choice: the energy ratio of non-synchronous to synchronous content
depends on how strong the forced vibration is -- heavy tooth-passing
vibration hides chatter, a light cut exaggerates it -- and on the broadband
noise; a line above the local floor does not.  White noise alone gives a
peak-over-median of a few dB in a band of hundreds of bins (chi-square with
~2 x segments degrees of freedom: P(> 15 dB) < 1e-20 per bin), a chatter
line at the sensor's noise level per bin already stands ~10 dB above it.

Decisions
---------
``chatter`` starts when the indicator has stayed at or above
``threshold_db`` for ``min_duration`` (the longer of ``min_duration_s`` and
``min_duration_revolutions`` revolutions) and ends when it has stayed below
``release_db`` that long (hysteresis: between the two nothing changes).  An analysis
that cannot see the episode's line -- its frequency inside the comb of the spectrum it
listened in -- is no evidence that the chatter ended: for ``BLIND_HOLD_WINDOWS`` windows
after the line was last seen it counts as the hysteresis band.  After a clearing, the fine
(long) window starts no episode until it lies wholly after the clearing: it still holds the
old episode's line (after a gap the short window refills first and clears a decaying
chatter, and the refilled long window decided it again).

Forced-level steps
------------------
A step in the depth or the radial engagement scales every forced line at once,
and a step's spectrum falls off only as 1/frequency: inside one window it
spreads a strong line's power over the whole band, far outside any comb.
Without a guard a hard 20 % depth step of lines 75 dB over the noise raised
the indicator to 16-20 dB at four of the eight benchmark speeds (chatter
decided in a stable cut at two), and a hard 10 % <-> 90 % step was decided
as chatter at five of eight.  So
every analysis also measures how abruptly the forced lines changed inside its
window (:func:`.spectrum.forced_step_db`: the levels of the harmonics that
stand 40 dB or more over the floor in half-segment blocks, their median per
block, the largest second difference -- a ramp does not count, chatter next to
one harmonic neither, nor next to many: a candidate line over the release brings
its family f_c + j f_T, as far from a whole residue class of harmonics as f_c is, and
those harmonics stay out of the median); over ``transient_db`` (0.5 dB), and over
``STEP_NOISE_SIGMAS`` (4) times what the noise alone moves that history by (a lone
line 35-40 dB over the floor scatters by 0.5-1.1 dB), the window holds a step.
No decision either way (status 'waiting', timers restarted) while a window
holds a step.  From ``POST_STEP_REVOLUTIONS`` (8) revolutions after it (and at least
``min_segment_s``) the samples since the step alone are listened to: their line starts or
stops the minimum-duration timer but decides nothing (the ringing check below needs a
segment after the step).  Once a whole segment lies after it (``STEP_EDGE_SAMPLES``) the
newest segment alone decides, after 1.5 segments the usual window again (and the fine
analysis likewise with its own segments).  So the minimum data after a step is one
segment (16 revolutions, at least 40 ms), and the minimum duration may have run in its
second half: 800 rad/s, 2x and 3x the limit, 20 and 30 dB, 222 -> 159 ms in the latency
table (the timer started a hop later, and the analyses, a quarter segment apart rounded
down, fell 2 samples short of a segment after four hops).  A later window that sees the
same step at its start keeps the tighter time bound (``ChatterDetector._note_step``), and
a sighting that does not move the bound later keeps the timers.  Lines under 40 dB over
the floor (low SNR) are not checked: their leakage stays under the threshold.  (Chatter
at 800 rad/s, 44 Hz from harmonics 3, 11 and 27 -- half the strong lines -- moved their
median by 2.3 dB and was read as a step, and that step was re-timed a hop later: 35-45
dB of chatter waited 60-190 ms.  Since: latency median 144 -> 126 ms, the same 16/45 in
target.)

An **engagement** step (the arc widening at a corner) reshapes the lines instead of
scaling them -- one tooth's force pulse changes, in level and in phase -- and a
tooth-passing line on a mode can stand 40 dB over every other: at 1112 rad/s an arc
of 90 -> 60 deg changed that line by 0.6 dB, no median moved, and its leakage was
decided as chatter 65 Hz beside it (1481 Hz, 26-30 dB).  So the window's check also
follows each strong line's complex amplitude per block (``forced_step_db`` with the
floor): a change of its evolution that comes back a hop or two later (a step; chatter
growing in the lobe changes it for good), whose leakage ``LEAK_BINS`` away
(d^2 / (pi x)^2 of the line's power for an amplitude change by the fraction d)
would reach ``LEAK_DB`` (10 dB) over the floor, is a step too; and a change in the
newest hop that may be one holds the decision (hysteresis band, timers restarted) until
the next hops tell -- for at most ``PENDING_HOLDS`` (2) analyses in a row: a step's
change comes back by then, growth goes on.  A window whose floor the leakage lifted so far that no line stands
40 dB over it checks the lines of the window before (only while a window can still
hold that step: a step down can leave every line weak for good); the half-segment look also counts
the median size of the tooth-passing lines' changes.  Cost: one latency case later
(800 rad/s 3x 30 dB: 253 -> 285 ms, chatter growing inside a strong lobe); one earlier
(1935 rad/s 3x 20 dB: 97 -> 71 ms).

A step also **rings** the least-damped mode (its static share of the force step,
dF / k for one mode), and near the limit that ringing decays slowly: 2-10 1/s at
90 % of the limit in the benchmark (``SyntheticCut.step_ringing``), a line up to
74 dB over the noise lasting longer than the wait.  Without more, 45 of 236 hard
10 % <-> 90 % steps were decided as chatter.  Two checks answer it: (1) the median
change of the levels of the tooth-passing harmonics standing ``ABRUPT_LINE_DB`` (20
dB) over the noise in their lobes, from one half segment to the newest (the one
before agreeing with its own predecessor), reaching ``ABRUPT_STEP_DB`` (3 dB) is a
step noted at once -- the check above sees a step from weak lines (10 %
depth) only an analysis or two later, and the ringing is there from the start; (2)
within ``RING_WATCH_S`` of a step, a line over the release whose power at its
frequency in blocks after the step (long enough to keep the nearest harmonic off
the main lobe -- or, with the harmonic removal, half a segment with the harmonics
fitted and removed from each block first: a mode ringing 17 Hz from harmonic 2 at 1112
rad/s, which the removal hears and the masked comb hid, needed 206 ms blocks and was
decided as chatter 25 times in the 236 ringing steps) falls faster than
``RING_DECAY_PER_S`` (1 1/s, by a regression with
two standard errors) is a stable mode ringing -- and so is one whose levels fall without
the regression confirming it when a matrix pencil (:mod:`.decay`) gives its decay as
``PENCIL_DECAY_PER_S`` (1.2 1/s) or more over the time since the step and over its later
half (a speed ripple's sidebands and a harmonic's leftover share the blocks' main lobe,
beat with the ringing line and scatter its levels: 13 false alarms in 236 ringing steps
under 0.3 % at 40 Hz, 0 with the pencil) --: it neither starts nor ends an
episode, and the reason says its decay rate (the cut's own damping at that depth,
a margin a machinist can use).  With both: 0 false alarms in those 236 steps; the
latency table is unchanged but for one case (1935 rad/s, 3x, 20 dB: 71 -> 97 ms,
still in target).  Chatter grows or holds, so it is not held back; a ringing slower than
1 1/s (a cut within a few per cent of its limit) is not told from chatter.

Speed ripple
------------
A ripple of the true spindle speed at f_r (a drive's speed loop) phase-modulates
every harmonic: sideband pairs at k f_spin +- f_r whose power grows as k^2.  Beside
a forced line 75 dB over the noise they are lines of their own outside the comb,
and without a check a 0.03 % ripple at 40 Hz was decided as chatter at 4 of the 8
benchmark speeds.  So the strongest candidate, while it would count (at or over
``release_db``), is tested as a sideband (:func:`.spectrum.modulation_offset`: a
pair of equal lines about a harmonic, and the pairs the k^2 law predicts about the
other strong harmonics present); if it is one, the whole family is taken out
(:func:`.spectrum.modulation_mask`) and the next candidate tested, up to six
families (``modulation_check``; the status says "sidebands +-N Hz ... ignored").
Chatter is not a sideband family: its lines f_c + j f_T are one-sided about most
harmonics, and its one symmetric pair (about f_T / 2) has nothing at the same
offset about the tooth-passing harmonics.  The ripple also wobbles every strong line's
phase (0.15 rad on the 5960 Hz tooth-passing line at 4681 rad/s for 0.1 % at 40 Hz),
which the step guard's complex-amplitude check read as an engagement step at every
analysis: the detector waited through whole chatters (missed at 4681 and 6283 rad/s
with 0.1 %, at 7 of 8 speeds with 0.3 %).  So that check also follows the lines over up
to ``spectrum.HISTORY_BLOCKS`` blocks before the window: a change that recurs three or
more hops away, half as large or more, is a modulation, not a step (8/8 and 5/8 heard).
A strong ripple (0.3 %: readings spread over 0.6 %) still counts as a steady speed for
the harmonic removal (``REMOVAL_STEADY_SPREAD``), which hears chatter near a harmonic
through it (41/45 and 45/45 of the benchmark's chatter cases with 0.3 % at 40 and 80 Hz,
32 and 35 before); the fine analysis stops there.  Its index is no longer small at the
high harmonics (beta 0.51 at harmonic 40 of 1074 rad/s for 0.3 % at 40 Hz), so the k^2q
law misplaces the peers of a second sideband, and on a mode's flank the structure makes
a pair lopsided (31 and 41 dB under the 3671 Hz line at 1442 rad/s): such a line is tested
against the first pairs by the Bessel law of one index (``spectrum._second_sideband_of``;
126 false alarms in 10 min of the benchmark's stable cuts with 0.3 % at 40 Hz before it).
At 4681 rad/s the fit of a constant speed fails under 0.3 % at 40 Hz (the tooth-passing
line's sidebands ~10 % of its power) and chatter 2.4 bins from harmonic 2 stays masked.

Period doubling (even number of teeth)
--------------------------------------
A flip chatter (Floquet multiplier through -1, the flip lobes of low radial
immersion) vibrates at f_T / 2 + j f_T.  For an even S those are the spindle
harmonics k = (S/2)(2m + 1) -- inside the comb, where the line indicator cannot hear
them (and a fused "clean signal in a predicted lobe" would be wrong).  So every
analysis also measures, in the newest half segment (8 revolutions), the power of each
half-tooth harmonic in the listening bands over the power of its **neighbours**: the
nearest other harmonic on either side standing ``FLIP_NOISE_DB`` (20 dB) over the noise
in its lobe, chosen when the baseline starts and kept with it
(:func:`.spectrum.half_tooth_levels`, ``HalfToothLevels.neighbours``).  Every harmonic's
forced part is one tooth's force pulse f_k times the teeth's sum
sum_j c_j e^(2 pi i j k / S) (``synthetic.static_force_harmonics``): a depth step scales
them all alike, and an engagement change reshapes f_k, which is smooth in k -- so the
ratio to the neighbours stays put through both while the cut is stable, and a flip
chatter grows it.  (With uneven teeth, which force the half-tooth harmonics, the ratio
to all the other harmonics, used first, moved by 8 dB when the arc went from 20 to 45
deg and by 19 dB from 10 to 60 deg, Example 4 at 600 rad/s: up to the 10 dB threshold
and over it; the ratio to the neighbours by 1-2 dB.)  The **half-tooth
rise** is the harmonic's power over the larger of (a) its baseline, the lowest ratio
since the speed settled, times today's reference and (b) ``FLIP_NOISE_DB`` over the
noise in its lobe; at or over ``flip_rise_db`` (10 dB) it counts like the indicator
over its threshold, under ``flip_release_db`` (5 dB) as below the release (same minimum
duration).  A ratio enters the baseline only as the geometric mean of two consecutive
measurable looks that agree within ``FLIP_AGREE_DB`` (3 dB), both **settled**: a half
segment holding a depth or engagement step mixes the two cuts' lines with the step's
leakage and its ratio dips by up to 10 dB, which as a baseline read as a 10 dB rise
afterwards.  A look is settled when the forced spectrum's shape (the other harmonics
standing ``FLIP_SHAPE_LINE_DB`` over the noise, ``spectrum.forced_shape``) has moved at
most ``FLIP_SETTLED_DB`` (RMS) since the look before -- or cannot be compared, unless
looks at this speed could and a step is within a segment (its leakage lifts the floor
over the lines) --, its own reference lines at most twice that, no step is noted in
its half segment and no strong line changed in the newest hop as a step would; an
unsettled look raises no rise over the latest settled one's.  When a settled shape is
``FLIP_RESHAPE_DB`` (1 dB RMS) from the baseline's, or a reference line moved that
much in it, the baselines start again at that look (a new engagement).  A look whose
reference harmonics stand under ``FLIP_REF_DB`` (10 dB) over the noise (drowned by a
step's leakage) does not count; a harmonic's first measurable look claims no rise (no
baseline yet), unless it grew out of the noise: a harmonic first measured (over the
clamp) after looks under it is measured from the clamp, not from where it was first
seen (a fast growth can cross between two looks).  When the half segment's comb leaves
fewer than ``MIN_FREE_BINS`` bins (uneven teeth: every harmonic strong, 8 bins apart),
its noise floor is the short window's (a density: the same unit^2/Hz).  It decides even
while the line waits after a depth step, once its half segment lies after the step; and
the step guard does not watch the half-tooth harmonics (a flip growing there read as a
step and held the decision).  The baseline restarts when the speed moves; a flip chatter
already at its limit cycle when the speed settles is not seen, nor one whose harmonic
never rises 10 dB over a strong forced response.  Example 4, 8 teeth, down-milling
160-180 deg (``test/benchmarks/bench_flip.py``): 27/27 flip cuts heard (the line
indicator alone: 0), median 260 ms with the cosine runout and 253 ms with 5 % uneven
teeth (``--tooth-runout 0.05``), 0 false alarms over stable, depth-stepped and
engagement-stepped or ramped cuts (README); the old all-harmonics reference gave 26 false
period doublings in 60 s of 10 <-> 60 and 10 <-> 90 deg arc steps with uneven teeth.

Minimum data
------------
No decision before the detector holds one full window of contiguous
samples at a known spindle speed: ``segment_revolutions x (segments + 1) / 2``
revolutions (24 with the defaults: 16-revolution segments, 2 of them, 50 %
overlap), at least ``(segments + 1) / 2`` x the longer of ``min_segment_s``
and 256 samples (60 ms at 20 kHz) -- e.g. 1393 rad/s (221.7 Hz): 108 ms;
500 rad/s: 302 ms; above 4000 rad/s: 60 ms (``DetectorSettings.needed_s``).
After a gap the window fills again before the next
decision; the last decision is held meanwhile.

Units: s, Hz, rad/s; the signal in any unit (only ratios are used).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, replace

import numpy as np

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.core.median import median
from chatter_monitor.detection.buffer import ChunkClock, Gap, SampleRing
from chatter_monitor.detection.decay import decay_rate
from chatter_monitor.detection.harmonics import (remove_harmonics, residual_spectrum,
                                                 spindle_frequency_hz)
from chatter_monitor.detection.listening import ChatterFrequencies, listening_mask
from chatter_monitor.detection.speed_check import slip_factor
from chatter_monitor.detection.spectrum import (chatter_family_hz, forced_shape, forced_step_db,
                                                half_tooth_levels, harmonic_comb, lobe_sums,
                                                kaiser_window, modulation_mask,
                                                modulation_offset, noise_floor, peak_frequency,
                                                segment_length, segment_psds, shape_change_db, shape_moves,
                                                strong_harmonics, window_samples, LEAK_DB,
                                                STRONG_LINE_DB)

WAITING, CLEAN, CHATTER = "waiting", "clean", "chatter"
#: a half-tooth harmonic is measured (and its rise counted) from this far over the noise
#: in its main lobe (dB): the noise alone never gets the rise to ``flip_rise_db``
FLIP_NOISE_DB = 20.0
#: after a forced-level step, a line whose level in blocks after the step falls faster
#: than this (1/s, amplitude; a regression over them, two standard errors) is the step's
#: ringing of a stable mode, not chatter (which grows or holds); watched RING_WATCH_S (s)
RING_DECAY_PER_S = 1.0
#: the decay rate (1/s) the matrix pencil must show, over the time since the step and over
#: its later half, for a line whose levels fall without the regression confirming it
PENCIL_DECAY_PER_S = 1.2
RING_WATCH_S = 1.0
#: fewer blocks than this since the step cannot tell a ringing from chatter: the regression
#: over 3-4 blocks (45-70 ms at 1112 rad/s) under a speed ripple's 1-2 dB scatter confirms
#: no decay, and a line whose levels do not grow (at RING_DECAY_PER_S) is held undecided
#: until there are this many (3 false alarms in 708 ringing steps under a 0.3 % ripple at
#: 40 Hz, each a hop before the fifth block confirmed the decay)
RING_MIN_BLOCKS = 5
#: a line within this (Hz) of one whose decay since the same step was told is that line
RING_SAME_HZ = 5.0
#: from this many revolutions after a step (and ``min_segment_s``) until a whole segment
#: lies after it, the samples since the step alone are listened to: they start (or stop)
#: the minimum-duration timer, and the first analysis with a whole segment after the step
#: decides -- a hop earlier than when the timer started there (at 800 rad/s a segment is
#: 126 ms, a hop 31 ms)
POST_STEP_REVOLUTIONS = 8.0
#: a segment that starts this few samples (or fewer) before a step's time bound lies after
#: it: the Kaiser window weighs them under 4e-4 (4 such samples against the ~1000 of full
#: weight: a 75 dB line's step leaks ~40 dB under the noise).  The analyses are a quarter
#: segment apart, rounded down, so four hops fall up to 3 samples short of a segment (and a
#: step timed at mid-block half a sample more): without it the newest segment alone waited
#: a fifth hop -- 31 ms at 800 rad/s
STEP_EDGE_SAMPLES = 4
#: the tooth-passing harmonics' levels in the newest half segment this far (dB, median of
#: their changes) from the one before, that one agreeing with its own predecessor, is a
#: step noted at once (``ChatterDetector._abrupt_step``)
ABRUPT_STEP_DB = 3.0
#: a strong line's change in the newest hop that may be a step under way holds the
#: decision for at most this many consecutive analyses (a step's change comes back)
PENDING_HOLDS = 2
#: an episode's line that the short analysis cannot see -- its frequency inside the comb
#: of the spectrum it listened in -- does not end the episode, for at most this many
#: windows after the line was last seen (1074 rad/s: chatter 1.5 bins from harmonic 2,
#: 40 dB over the noise, fell under the masked comb's claim whenever the fit of the
#: harmonic took part of it, and the episode was cleared and decided again three times)
BLIND_HOLD_WINDOWS = 2.0
#: (only tooth-passing harmonics this far over the noise in their lobe, dB, are watched)
ABRUPT_LINE_DB = 20.0
#: two consecutive half-tooth looks whose ratios agree this closely (dB) enter the baseline
FLIP_AGREE_DB = 3.0
#: a half-tooth look counts only while each of its reference harmonics stands this far
#: (dB) over the noise in its lobe (they are chosen at FLIP_NOISE_DB)
FLIP_REF_DB = 10.0
#: the forced spectrum's shape (the other harmonics' levels, ``spectrum.forced_shape``)
#: this far (RMS dB) from the baseline's, in two consecutive looks agreeing within
#: FLIP_SETTLED_DB, is a new engagement: the half-tooth baselines start again there
FLIP_RESHAPE_DB = 1.0
FLIP_SETTLED_DB = 0.5
#: (the shape is taken from the lines this far over the noise in their lobes, dB: their
#: levels are known to +-0.2 dB; with fewer than 3 in common it cannot tell)
FLIP_SHAPE_LINE_DB = 35.0
#: a half segment whose comb leaves fewer free bins takes the short window's noise floor
MIN_FREE_BINS = 16
#: the speed readings of a steady window (``ChatterDetector._steady``) spread over at most
#: this many ``speed_tolerance``s (the halves' means tell a drift) -- for the fine analysis
#: and the half-tooth watch; the harmonic removal listens through a stronger ripple (0.3 %
#: at 40 Hz spreads the readings over 0.6 %, 3 tolerances), ``REMOVAL_STEADY_SPREAD``
STEADY_SPREAD = 2.5
REMOVAL_STEADY_SPREAD = 4.0
#: the speed readings' unit is checked against the signal's own lines (``speed_check``)
#: this often (signal s) while the speed holds still, over this much signal (or the
#: window a decision needs, if longer)
UNIT_CHECK_S = 0.25


@dataclass(frozen=True)
class DetectorSettings:
    """Detector settings (SI).  See the module docstring for their roles."""

    sample_rate_hz: float
    teeth: int
    threshold_db: float = 15.0
    release_db: float = 10.0
    min_duration_s: float = 0.01
    min_duration_revolutions: float = 3.0
    segment_revolutions: float = 16.0
    min_segment_s: float = 0.04
    long_factor: int = 4                  # second, finer analysis (0 or 1: off)
    reference_bandwidth_hz: float = 25.0  # the indicator: line power over the noise in this band
    segments: int = 2
    transient_db: float = 0.5             # forced-level step in the window (forced_step_db): no decision
    modulation_check: bool = True         # speed-ripple sidebands are not chatter (modulation_offset)
    harmonic_removal: bool = True         # short analysis: listen with the harmonics removed
    flip_rise_db: float = 10.0            # period doubling, even S: half-tooth harmonic risen by (0: off)
    flip_release_db: float = 5.0
    band_fraction: float = 0.15
    speed_tolerance: float = 2e-3        # relative uncertainty of the speed reading
    gap_tolerance_s: float = 0.02
    min_frequency_hz: float = 20.0
    max_frequency_fraction: float = 0.45  # of the sample rate (anti-alias roll-off)
    min_spindle_hz: float = 1.0           # below: spindle stopped, no decision

    def __post_init__(self):
        checks = (("sample_rate_hz", self.sample_rate_hz, 100.0, 1e6),
                  ("threshold_db", self.threshold_db, 3.0, 60.0),
                  ("release_db", self.release_db, 0.0, 60.0),
                  ("min_duration_s", self.min_duration_s, 0.0, 10.0),
                  ("min_duration_revolutions", self.min_duration_revolutions, 0.0, 1000.0),
                  ("segment_revolutions", self.segment_revolutions, 2.0, 200.0),
                  ("min_segment_s", self.min_segment_s, 0.0, 10.0),
                  ("reference_bandwidth_hz", self.reference_bandwidth_hz, 0.01, 1e5),
                  ("transient_db", self.transient_db, 0.0, 60.0),
                  ("flip_rise_db", self.flip_rise_db, 0.0, 60.0),
                  ("flip_release_db", self.flip_release_db, 0.0, 60.0),
                  ("band_fraction", self.band_fraction, 0.01, 1.0),
                  ("speed_tolerance", self.speed_tolerance, 0.0, 0.1),
                  ("gap_tolerance_s", self.gap_tolerance_s, 1e-4, 10.0),
                  ("min_frequency_hz", self.min_frequency_hz, 0.0, 1e6),
                  ("max_frequency_fraction", self.max_frequency_fraction, 0.05, 0.5))
        for name, v, lo, hi in checks:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not (lo <= v <= hi):
                raise ConfigError(f"{name}: must be a number in [{lo:g}, {hi:g}], got {v!r}")
        if isinstance(self.teeth, bool) or not isinstance(self.teeth, (int, np.integer)) \
                or not (1 <= self.teeth <= 1000):
            raise ConfigError(f"teeth: must be an integer in [1, 1000], got {self.teeth!r}")
        if isinstance(self.long_factor, bool) or not isinstance(self.long_factor, (int, np.integer)) \
                or not (0 <= self.long_factor <= 16):
            raise ConfigError(f"long_factor: must be an integer in [0, 16], got {self.long_factor!r}")
        for name in ("modulation_check", "harmonic_removal"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.segments, bool) or not isinstance(self.segments, (int, np.integer)) \
                or not (1 <= self.segments <= 32):
            raise ConfigError(f"segments: must be an integer in [1, 32], got {self.segments!r}")
        if self.release_db > self.threshold_db:
            raise ConfigError(f"release_db: must not exceed threshold_db ({self.threshold_db:g}), "
                              f"got {self.release_db:g}")
        if self.flip_rise_db > 0 and self.flip_release_db > self.flip_rise_db:
            raise ConfigError(f"flip_release_db: must not exceed flip_rise_db "
                              f"({self.flip_rise_db:g}), got {self.flip_release_db:g}")

    def segment(self, speed_rad_s: float) -> int:
        """Samples per spectral segment at ``speed_rad_s``: ``segment_revolutions``
        revolutions, at least ``min_segment_s`` and 256 samples."""
        f = speed_rad_s / (2 * math.pi)
        return max(segment_length(self.sample_rate_hz, f, self.segment_revolutions),
                   int(math.ceil(self.min_segment_s * self.sample_rate_hz)))

    def window_revolutions(self) -> float:
        return self.segment_revolutions * (self.segments + 1) / 2.0

    def needed_samples(self, speed_rad_s: float) -> int:
        """Samples of contiguous signal needed for a decision at ``speed_rad_s``."""
        return window_samples(self.segment(speed_rad_s), self.segments)

    def needed_s(self, speed_rad_s: float) -> float:
        return self.needed_samples(speed_rad_s) / self.sample_rate_hz

    def min_duration(self, speed_rad_s: float) -> float:
        f = speed_rad_s / (2 * math.pi)
        revs = self.min_duration_revolutions / f if f > 0 else 0.0
        return max(self.min_duration_s, revs)


@dataclass(frozen=True)
class Detection:
    """The detector's state after an analysis (times in signal seconds).

    ``status``: 'waiting' (not enough data, no speed, spindle stopped), 'clean'
    or 'chatter'; ``chatter`` is the decision (held through a wait after a gap);
    ``onset_s`` when the current chatter episode was decided; ``indicator_db``
    and ``chatter_frequency_hz`` from the last analysis (None while waiting).
    ``flip_rise_db``: how far the strongest half-tooth harmonic has risen over its
    level since the speed settled (even S; None when not watched); ``kind``:
    'line' (the indicator decided) or 'period_doubling' (the rise did).
    """

    t_s: float
    status: str
    chatter: bool
    indicator_db: float | None
    threshold_db: float
    release_db: float
    chatter_frequency_hz: float | None
    onset_s: float | None
    spindle_speed_rad_s: float | None
    reason: str = ""
    listening_from_model: bool = False
    gaps: int = 0
    flip_rise_db: float | None = None
    kind: str = "line"
    #: the signal's lines are the harmonics of the speed reading x this factor (60 / 2 pi
    #: or its inverse), not of the reading: a speed in the wrong unit; the detector waits
    #: (None: the lines fit the reading, or cannot tell)
    speed_slip_factor: float | None = None
    #: the window a decision needs holds one value only: a dead, disconnected or muted
    #: sensor (a real one always has noise); the detector waits
    signal_flat: bool = False

    def to_dict(self) -> dict:
        from dataclasses import asdict
        return asdict(self)


@dataclass
class Spectrum:
    """The last analysis, for plots (Rerun) and tests."""

    t_s: float
    freqs_hz: np.ndarray
    psd: np.ndarray
    floor: np.ndarray
    comb: np.ndarray           # bool per bin (synchronous)
    listen: np.ndarray         # bool per bin
    harmonics_hz: np.ndarray   # spindle harmonics k f_spin in the band
    tooth_harmonics_hz: np.ndarray
    predicted_hz: np.ndarray   # the map's chatter frequencies at this speed
    peak_hz: float | None
    indicator_db: float | None
    reference_db: float = 0.0  # 10 log10(T x reference bandwidth): indicator = lines_psd/lines_floor - this
    #: the spectrum the indicator is read from (the harmonics removed, harmonics.py), its
    #: floor and its free bins; None: psd, floor and ~comb themselves
    lines_psd: np.ndarray | None = None
    lines_floor: np.ndarray | None = None
    lines_free: np.ndarray | None = None


@dataclass
class Event:
    """A decision change: 'onset' or 'cleared' at signal time t_s."""

    kind: str
    t_s: float
    chatter_frequency_hz: float | None
    indicator_db: float | None
    spindle_speed_rad_s: float | None
    heard: str = "line"         # what decided it: 'line' or 'period_doubling' (Detection.kind)


LINE, PERIOD_DOUBLING = "line", "period_doubling"


def ring_block_ends(total: int, hop: int, reach: int, most: int = 24) -> np.ndarray:
    """Where the ringing check's blocks end, in samples back from the newest (``total``
    samples so far in the stream; oldest first): the newest, and earlier analyses' ends
    (every ``hop``) at most ``reach`` back -- all of them while they are ``most`` or fewer,
    else every 2nd, 4th, ... analysis', counted from the start of the stream, the
    smallest such step that leaves ``most`` in all (so 12-24 blocks).  They spread over
    the whole time since the step (a ringing that has died into the noise in the newest
    blocks still shows its decay -- the 4x longer window can hold it after the newest
    quarter segments have lost it), and a block, once placed, stays where it is at the
    later analyses: its samples are cleaned of their harmonics once (``_ring_blocks``).
    Before, 12 blocks were spread evenly and every analysis moved them all (12 blocks
    cleaned a check: 37 ms of a 1024-sample chunk's 51 ms at 2427 rad/s in the bundled
    bag's strongest chatter); a grid of at most 12 (6-12 blocks) lost decays the even 12
    had told (3 false alarms the even 12 did not give in 520 single ringing steps under a
    0.3 % ripple at 40 Hz; none of them with 12-24)."""
    m = np.arange(1, reach // hop + 1)                  # earlier analyses, hops back
    q = total // hop
    step = 1
    while True:
        older = m[(q - m) % step == 0]
        if older.size <= most - 1:
            break
        step *= 2
    return np.concatenate([older[::-1] * hop, [0]]).astype(int)


#: ring_verdict's answers: a decay told; not growing, too early to tell; not growing after
#: a decay told since this step
DECAYS = "decays"
EARLY = "early"
STILL = "still"


def ring_verdict(ts_s: np.ndarray, levels_db: np.ndarray, told_before: bool,
                 pencil) -> tuple[str | None, float | None]:
    """The ringing check's decision from a line's power (dB, any reference) in blocks ending
    at ``ts_s`` (s) since a forced-level step:

    * ``(DECAYS, rate)`` (rate 1/s of the amplitude): it falls faster than
      ``RING_DECAY_PER_S`` by a regression with two standard errors, or, falling but not
      confirmed so, ``pencil()`` (the matrix pencil's decay rate over the whole time since
      the step and over its later half, the smaller, or None: stationary lines in the
      blocks' main lobe -- a harmonic's leftover, a speed ripple's sidebands -- scatter the
      levels, and the pencil gives those poles of their own) is ``PENCIL_DECAY_PER_S`` or
      faster.  A ringing decays so; chatter grows (0 of the 45 latency cases' analyses,
      10 of the ripple-and-ringing ones', each after its case's onset);
    * ``(EARLY, None)``: not confirmed, not growing at ``RING_DECAY_PER_S``, fewer than
      ``RING_MIN_BLOCKS`` blocks;
    * ``(STILL, None)``: not confirmed, not growing, and its decay since this step was told
      before (``told_before``): a level the ripple scatters up breaks the regression for a
      hop or two, and the pencil over the later half may not tell then either (a false
      alarm at 0.70 s in a single ringing step under a 0.3 % ripple at 40 Hz: 59.2, 58.7,
      57.8, 57.1 dB told, then 58.2);
    * ``(None, None)``: nothing told (growing, or not confirmed with enough blocks).

    The detector holds a line undecided (neither an onset nor a clearing) on EARLY and
    STILL."""
    count = ts_s.size
    coef = np.polyfit(ts_s, levels_db, 1)
    resid = levels_db - np.polyval(coef, ts_s)
    se = math.sqrt(float(np.sum(resid ** 2)) / max(count - 2, 1)
                   / max(float(np.sum((ts_s - ts_s.mean()) ** 2)), 1e-18))
    per_np = 20 * math.log10(math.e)               # dB of the power per neper of amplitude
    rate = -coef[0] / per_np
    undecided = None
    if coef[0] < per_np * RING_DECAY_PER_S:
        if count < RING_MIN_BLOCKS:
            undecided = EARLY
        elif told_before:
            undecided = STILL
    if coef[0] + 2 * se >= -per_np * RING_DECAY_PER_S:
        if coef[0] >= 0:
            return undecided, None
        pencil_rate = pencil()
        if pencil_rate is None or pencil_rate < PENCIL_DECAY_PER_S:
            return undecided, None
        rate = pencil_rate
    return DECAYS, float(rate)


def _pencil_decay(since: np.ndarray, fs: float, peak_hz: float) -> float | None:
    """The smaller of the matrix pencil's decay rates (1/s) of the line at ``peak_hz`` over
    ``since`` (the samples since the step) and over its later half; None if either has
    none (:func:`.decay.decay_rate`)."""
    whole = decay_rate(since, fs, peak_hz)
    later = decay_rate(since[since.size // 2:], fs, peak_hz)
    if whole is None or later is None:
        return None
    return min(whole, later)


class ChatterDetector:
    """Feeds on signal chunks and spindle speeds, decides chatter / clean.

    Times: ``add_chunk(samples, t_end_s)`` takes the time of the chunk's last
    sample on the same clock as ``set_speed(speed, t_s)``; without it the
    detector keeps a sample clock (sample count / rate from 0, advanced by the
    time a gap lost) and ``set_speed(speed)`` means "at the end of the signal so
    far" -- what the node uses, so decisions are timed by the signal, not by
    when Python got round to a chunk.  ``stamp_s`` (the chunk's source stamp)
    drives the gap check when given, else ``t_end_s`` or the sample clock.
    """

    def __init__(self, settings: DetectorSettings, frequencies: ChatterFrequencies | None = None,
                 *, keep_spectrum: bool = True):
        self.settings = settings
        self.frequencies = frequencies or ChatterFrequencies(None)
        self.keep_spectrum = keep_spectrum
        self.clock = ChunkClock(settings.sample_rate_hz, settings.gap_tolerance_s)
        self.ring = SampleRing(4096)
        self.events: list[Event] = []
        self.gap_log: list[Gap] = []
        self.spectrum: Spectrum | None = None
        self.analyses = 0
        self.samples_in = 0
        self._speeds: list[tuple[float, float]] = []   # (signal s, rad/s) in time order
        self._speed_times: list[float] = []            # ... their times, for bisection
        self._latest_speed: float | None = None
        self._since_analysis = 0
        self._t_end: float | None = None
        self._offline_t = 0.0
        self._clock_n: int | None = 0         # samples on the sample clock (None: off the grid)
        self.end_stamp_s: float | None = None # the stamp of the latest chunk taken in (s)
        self.chatter = False
        self.onset_s: float | None = None
        self._above_since: float | None = None
        self._fine = None
        self._short_free = None               # (freqs, free bins) the short analysis listened in
        self._episode_hz: float | None = None # an episode's line, where it was last seen
        self._episode_seen_s = -math.inf      # ... and when
        self._below_since: float | None = None
        self._step_at = -math.inf             # the latest forced-level step (signal s)
        self._cleared_at = -math.inf          # the latest clearing of an episode (signal s)
        self._step_from = -math.inf           # ... the earliest it can have happened
        self._pending_run = 0                 # consecutive analyses with a step under way
        self._residuals: dict = {}            # segments' harmonics-removed spectra (harmonics.py)
        self._ring_blocks: dict = {}          # the ringing check's harmonics-removed blocks
        self._ring_told = None                # (step s, line Hz) whose decay it last told
        self._post_since = None               # the timer a post-step line started (s)
        self._step_db = 0.0
        self._step_leak: float | None = None
        self._flip_base: dict[int, float] = {}   # half-tooth order -> lowest power / reference
        self._flip_bound: dict[int, float] = {}  # -> the most it can have been while unmeasured
        self._flip_speed: float | None = None    # the steady speed of that baseline
        self._flip_ref: dict[int, tuple[int, ...]] = {}   # -> its reference harmonics
        self._flip_last: dict[int, float] = {}   # -> the ratio of its latest measurable look
        self._flip_rise_was: dict[int, float] = {}   # -> its rise at the latest settled look
        self._flip_shape = None                  # forced_shape of the baselines' engagement
        self._flip_prev_shape = None             # ... of the latest look
        self._flip_shapes_seen = False           # a look at this speed had a shape
        self.flip_reanchors = 0                  # baselines started anew on a new engagement
        self._short_floor = None                 # (Hz, floor) of the latest short window
        self._strong_orders = None               # (orders, s) its strong harmonics, seen when
        self._step_while_ramp = False            # the latest step noted while the speed changed
        self._episode_kind = LINE
        self._forced_looks: list[tuple[float, float]] = []   # (t, forced total dB), half segments
        self._slip: float | None = None          # the speed readings' unit slip factor (speed_check)
        self._unit_checked: tuple[float, float] | None = None   # (signal s, rad/s) of its latest check
        self.state = Detection(t_s=0.0, status=WAITING, chatter=False, indicator_db=None,
                               threshold_db=settings.threshold_db, release_db=settings.release_db,
                               chatter_frequency_hz=None, onset_s=None, spindle_speed_rad_s=None,
                               reason="no signal yet")

    # ------------------------------------------------------------------ inputs
    def set_speed(self, speed_rad_s: float, t_s: float | None = None) -> None:
        """A spindle speed reading (rad/s) at time ``t_s`` (default: now on the signal clock)."""
        t = self._offline_t if t_s is None else float(t_s)
        if not math.isfinite(speed_rad_s):
            return
        # kept in time order (a reading dated before the latest goes where it belongs), so
        # a window's readings are found by bisection: scanning 4096 readings in every
        # analysis was a tenth of the detector's time at 100 Hz of speed readings
        i = bisect.bisect_right(self._speed_times, t)
        self._speed_times.insert(i, t)
        self._speeds.insert(i, (t, float(speed_rad_s)))
        self._latest_speed = float(speed_rad_s)
        if len(self._speeds) > 4096:
            del self._speeds[:2048]
            del self._speed_times[:2048]

    def _speed_values(self, t0: float, t1: float, right_closed: bool = True) -> list[float]:
        """The readings (rad/s) dated in [t0, t1] ([t0, t1) unless ``right_closed``)."""
        times = self._speed_times
        i0 = bisect.bisect_left(times, t0)
        i1 = (bisect.bisect_right if right_closed else bisect.bisect_left)(times, t1)
        return [v for _, v in self._speeds[i0:i1]]

    def _speed_range(self, t0: float, t1: float) -> tuple[float, float] | None:
        """The lowest and highest speed (rad/s) in [t0, t1], the reading before it
        included (the speed at t0); only readings after it: the first."""
        sp = self._speeds
        if not sp:
            return None
        inside = self._speed_values(t0, t1)
        i0 = bisect.bisect_left(self._speed_times, t0)
        if i0 > 0:
            inside.append(sp[i0 - 1][1])
        if not inside:        # only readings after the window: take the first
            inside.append(sp[0][1])
        return min(inside), max(inside)

    def latest_speed(self) -> float | None:
        """The latest reading received (rad/s), None before the first."""
        return self._latest_speed

    def speed_readings(self) -> list[tuple[float, float]]:
        """The speed readings kept: (signal time s, rad/s), oldest first."""
        return list(self._speeds)

    @property
    def signal_end_s(self) -> float:
        """Signal time (s) of the end of the samples added so far (inside ``add_chunk``,
        from its start on: the end of the chunk being analysed)."""
        return self._offline_t

    def add_chunk(self, samples, t_end_s: float | None = None,
                  stamp_s: float | None = None, on_event=None, lost_before: int = 0) -> Detection:
        """Add consecutive samples; analyse as often as the hop allows; returns the state.
        ``lost_before``: chunks known lost just before this one (a gap, :class:`.ChunkClock`).
        With ``stamp_s`` (a delivery stamp, which can be late) a late chunk is held by the
        clock until the next one shows whether samples were lost: then this call analyses
        nothing, and the next analyses both.  ``end_stamp_s`` is the stamp of the chunk
        being analysed (the end of the signal so far, on the stamps' clock).

        ``on_event`` (no arguments) is called as soon as an analysis appends an event (an
        onset or a clearing), before the chunk's later analyses: a live caller publishes
        it without waiting for them (a 1024-sample chunk at high speed holds five)."""
        x = np.asarray(samples, dtype=float).ravel()
        fs = self.settings.sample_rate_hz
        if x.size == 0:
            return self.state
        exact = stamp_s is None          # no delivery stamp: the times are the samples' own
        if stamp_s is None:
            stamp_s = self._offline_t + x.size / fs if t_end_s is None else t_end_s
        for (x, t_end, _), gap, stamp in self.clock.admit((x, t_end_s, stamp_s), x.size,
                                                         stamp_s, lost_before, exact=exact):
            self._take(x, t_end, stamp, gap, on_event)
        return self.state

    def flush(self, on_event=None) -> Detection:
        """Analyse the late chunks the clock holds (no chunk came after them to show
        whether samples were lost: the stream stopped or paused) as contiguous."""
        for (x, t_end, _), gap, stamp in self.clock.release_held():
            self._take(x, t_end, stamp, gap, on_event)
        return self.state

    def _take(self, x: np.ndarray, t_end_s: float | None, stamp_s: float, gap: Gap | None,
              on_event) -> None:
        """One chunk the clock handed on (``gap``: samples missing before it)."""
        fs = self.settings.sample_rate_hz
        self.end_stamp_s = stamp_s
        # The sample clock counts whole samples (a gap advances it by the samples lost), and
        # every analysis time is (whole samples) / fs: the same floating-point times however
        # the signal is cut into chunks.  (Accumulated as floats they differed in the last
        # bits between 1024- and 256-sample chunks, and a comparison with a step's time went
        # the other way: one latency case, 1935 rad/s 2x, decided a hop later, 98 -> 111 ms.)
        missing = gap.missing_s if gap is not None else 0.0
        if t_end_s is None:
            if self._clock_n is not None:
                self._clock_n += x.size + round(missing * fs)
            else:
                t_end_s = self._offline_t + x.size / fs + missing
        else:
            n_end = float(t_end_s) * fs
            self._clock_n = round(n_end) if abs(n_end - round(n_end)) < 1e-3 else None
        if self._clock_n is None:     # a caller's end times off the sample grid
            self._offline_t = float(t_end_s)
        else:
            self._offline_t = t_end_s = self._clock_n / fs
        if gap is not None:
            self.gap_log.append(gap)
            self.ring.clear()
            self._pending_run = 0
            self._since_analysis = 0
            self._fine = None
            self._forced_looks = []
        if not np.all(np.isfinite(x)):
            # a NaN from the DAQ is a hole in the signal, like a gap
            self.gap_log.append(Gap(at_s=t_end_s, missing_s=x.size / fs, sample_rate_hz=fs))
            self.clock.gaps += 1
            self.ring.clear()
            self._pending_run = 0
            self._since_analysis = 0
            self.state = replace(self.state, t_s=t_end_s, status=WAITING, indicator_db=None,
                                 reason="non-finite samples in the chunk (treated as a gap)",
                                 gaps=self.clock.gaps)
            return
        self.samples_in += x.size
        # analyse at every hop boundary inside this chunk (decision times are exact)
        speed = self.latest_speed()
        hop = self._hop(speed)
        pos = 0
        while pos < x.size:
            take = min(x.size - pos, max(1, hop - self._since_analysis))
            self._append(x[pos:pos + take], speed)
            pos += take
            self._since_analysis += take
            if self._since_analysis >= hop:
                self._since_analysis = 0
                t = (t_end_s - (x.size - pos) / fs if self._clock_n is None
                     else (self._clock_n - (x.size - pos)) / fs)
                n_events = len(self.events)
                self._analyse(t)
                if on_event is not None and len(self.events) > n_events:
                    on_event()
                speed = self.latest_speed()
                hop = self._hop(speed)
        if gap is not None:
            self.state = replace(self.state, gaps=self.clock.gaps)

    def _hop(self, speed: float | None) -> int:
        s = self.settings
        if speed is None or speed / (2 * math.pi) < s.min_spindle_hz:   # (stopped: say so soon)
            return 1024
        return max(64, s.segment(speed) // 4)

    def _append(self, x: np.ndarray, speed: float | None) -> None:
        # (a spindle stopping -- readings of 1, 0.5, 0.01 rad/s -- needs no window: a window
        # of its revolutions would be gigabytes)
        stopped = not (speed and speed / (2 * math.pi) >= self.settings.min_spindle_hz)
        need = 8192 if stopped else self.settings.needed_samples(speed)
        cap = max(4096, 2 * need * max(1, self.settings.long_factor))
        if cap > self.ring.capacity or cap < self.ring.capacity // 4:
            self.ring.resize(cap)
        self.ring.append(x)

    # ------------------------------------------------------------------ analysis
    def _wait(self, t: float, speed, reason: str, flat: bool = False) -> Detection:
        self.state = replace(self.state, t_s=t, status=WAITING, indicator_db=None,
                             chatter_frequency_hz=self.state.chatter_frequency_hz if self.chatter
                             else None, spindle_speed_rad_s=speed, reason=reason,
                             gaps=self.clock.gaps, chatter=self.chatter, onset_s=self.onset_s,
                             speed_slip_factor=self._slip, signal_flat=flat)
        return self.state

    def _speed_slipped(self, t: float, speed: float, need: int) -> bool:
        """Are the speed readings in the wrong unit?  Checked every ``UNIT_CHECK_S`` of
        steady speed (and at once on a new speed) against the lines of the latest
        max(``UNIT_CHECK_S``, ``need`` samples) of signal (:func:`.speed_check.slip_factor`);
        the verdict holds between checks and while the speed changes.  A slip moves every
        spindle harmonic 9.55 times off, and the cut's own tooth-passing lines would be
        decided as chatter: the detector waits instead (``Detection.speed_slip_factor``)."""
        last = self._unit_checked
        fs = self.settings.sample_rate_hz
        if last is None or t - last[0] >= UNIT_CHECK_S - 0.5 / fs \
                or abs(speed - last[1]) > self.settings.speed_tolerance * last[1]:
            n = min(len(self.ring), max(need, int(round(UNIT_CHECK_S * fs))))
            if self._steady(t - n / fs, t):
                self._slip = slip_factor(self.ring.last(n), fs, speed)
                self._unit_checked = (t, speed)
        return self._slip is not None

    def _analyse(self, t: float) -> Detection:
        s = self.settings
        fs = s.sample_rate_hz
        speed = self.latest_speed()
        if speed is None:
            return self._wait(t, None, "no spindle speed yet")
        f_spin = speed / (2 * math.pi)
        if f_spin < s.min_spindle_hz:
            return self._wait(t, speed, f"spindle stopped ({speed:.1f} rad/s)")
        if f_spin >= 0.5 * fs:
            return self._wait(t, speed, f"the spindle frequency {f_spin:.4g} Hz is above half the "
                                        f"sample rate ({0.5 * fs:g} Hz): no spindle harmonic can be "
                                        f"told from chatter; sample faster")
        seg = s.segment(speed)
        need = window_samples(seg, s.segments)
        if len(self.ring) < need:
            self._pending_run = 0
            return self._wait(t, speed, f"collecting {need / fs * 1e3:.0f} ms of signal "
                                        f"({s.window_revolutions():g} revolutions at "
                                        f"{speed:.0f} rad/s): {len(self.ring) / fs * 1e3:.0f} ms so far")
        window = self.ring.last(need)
        if not window.max() > window.min():       # (a non-finite sample never gets here)
            self._pending_run = 0
            return self._wait(t, speed, f"the signal has been constant ({window[-1]:.6g}) for "
                                        f"{need / fs * 1e3:.0f} ms: a dead, disconnected or muted "
                                        f"sensor?", flat=True)
        if self._speed_slipped(t, speed, need):
            f = self._slip
            return self._wait(t, speed, f"the signal's lines are the harmonics of {f * speed:.0f} "
                                        f"rad/s, not of the spindle speed reading {speed:.0f} rad/s "
                                        f"({f:.3g} times it): is the speed in the wrong unit?")
        predicted = self.frequencies.at(speed)
        self.analyses += 1
        short = self._line(t, speed, seg, predicted, s.segments, keep=self.keep_spectrum)
        if short is not None and self._transient(short[3]):
            self._note_step(t, short, seg, s.segments)
        # (the half-tooth baselines follow every window, a step's too: power / reference
        # is the same on both sides of a depth step while the cut is stable)
        half = max(256, seg // 2)          # samples of the newest half segment's looks
        looks = self._half_tooth(t, speed, half, predicted)
        jump = self._abrupt_step(t, half / fs) if s.transient_db > 0 else None
        if jump is not None and jump > ABRUPT_STEP_DB and t - self._step_at > 0.5 * seg / fs:
            # an abrupt change of the forced level in the newest half segment: a step
            self._step_at = t - 0.5 * half / fs
            self._step_from = t - 1.5 * half / fs
            self._step_db = jump
            self._step_leak = None
            self._step_while_ramp = not self._steady(t - need / fs, t)
            self._above_since = self._below_since = None
            self._fine = None
        # (a strong line changed in the newest hop as a step would: no settled half-tooth look)
        pending = short is not None and short[3] is not None and len(short[3]) > 3 \
            and short[3][3] >= LEAK_DB
        flip = self._flip_rise(t, speed, need, looks, half, pending)
        self._pending_run = self._pending_run + 1 if pending else 0
        post = 0
        if t - need / fs < self._step_at:
            # a depth or engagement step inside the window: its leakage is everywhere.
            # Once a whole segment lies after it, the newest segment alone decides
            if self._segment_after_step(t, seg):
                short = self._line(t, speed, seg, predicted, 1, keep=self.keep_spectrum)
                if short is not None and self._transient(short[3]):
                    self._note_step(t, short, seg, 1)
            waiting = not self._segment_after_step(t, seg)      # (the bound may have moved)
            # (a half-tooth rise over its threshold decides as while the line waits, below)
            if waiting and not (flip is not None and flip[0] >= s.flip_rise_db):
                post = self._post_step_samples(t, speed)
                if post:
                    short = self._line(t, speed, post, predicted, 1, keep=self.keep_spectrum)
                    if short is not None and self._transient(short[3]):
                        self._note_step(t, short, post, 1)
                        short = None
                    waiting = short is None
            if waiting:
                self._fine = None
                # the half-tooth ratio does not move with a depth step: its newest half
                # segment decides as soon as it lies after the step (the line waits)
                if flip is not None and flip[0] >= s.flip_rise_db \
                        and t - half / fs >= self._step_at:
                    self._below_since = None
                    self._drop_post_timer()
                    self._decide(t, -math.inf, flip[1], speed, flip[0], PERIOD_DOUBLING)
                    if self.chatter:
                        return self._publish(t, speed, None, None, False, None, flip,
                                             PERIOD_DOUBLING, self._step_text(seg))
                else:
                    self._above_since = self._below_since = None
                return self._wait(t, speed, self._step_text(seg))
        best = short
        # the fine resolution: chatter close to a spindle harmonic (closer than the short
        # window resolves) is seen in a window long_factor times longer, when there is one
        if s.long_factor > 1:
            seg_l = seg * s.long_factor
            need_l = window_samples(seg_l, s.segments)
            # after a step: the newest long segment alone once it lies after the step
            parts = s.segments if t - need_l / fs >= self._step_at else 1
            ready = len(self.ring) >= need_l and t - seg_l / fs >= self._step_at
            # (only while the speed is steady: a long window of a speed ramp smears
            # every harmonic into a chirp, and steadiness is what it is for)
            if ready and self._steady(t - need_l / fs, t):
                # every 4th analysis (once per segment: it moves slowly), kept in between
                if self._fine is None or self.analyses - self._fine[0] >= 4 \
                        or self._fine[1] != (seg_l, parts):
                    self._fine = (self.analyses, (seg_l, parts),
                                  self._line(t, speed, seg_l, predicted, parts, keep=False,
                                             step_check=False))
                fine = self._fine[2]
                # a long window reaching back before the last clearing still holds that
                # episode's line: no evidence of a new one (after a gap the short window
                # refills first and clears a decaying chatter, then the long one, refilled,
                # heard its older, stronger part 28 dB over the noise and decided it again --
                # the chatter bag with one chunk lost at the depth step-down)
                if fine is not None and (best is None or fine[0] > best[0]) \
                        and (self.chatter or t - need_l / fs >= self._cleared_at):
                    best = fine
            else:
                self._fine = None
        if best is None:
            why = ("speed changing too fast for a spectrum" if not self._steady(t - need / fs, t)
                   else f"the spindle harmonics ({f_spin:.4g} Hz apart) leave no free bins below "
                        f"{s.max_frequency_fraction * fs:g} Hz at this sample rate")
            return self._wait(t, speed, f"the harmonic comb covers every listening band ({why})")
        indicator, peak, from_model, _, modulation_hz = best
        rise, flip_hz, _ = flip if flip is not None else (None, None, None)
        # (an analysis of the samples since a step alone decides nothing: the first with a
        # whole segment after it tells a ringing)
        ringing = self._ringing(t, peak, speed, seg) if indicator >= s.release_db and not post \
            else None
        # a step's ringing over the release neither starts nor ends an episode
        indicator_used = min(indicator, s.threshold_db - 1e-9) if ringing else indicator
        if pending and self._pending_run <= PENDING_HOLDS:
            # a strong line changed in the newest hop as a step would: until the next
            # hops tell, nothing starts or ends (the hysteresis band: timers restart).
            # A step's change comes back within a hop or two (the leakage check then
            # notes it); one that goes on, analysis after analysis, is a line growing in
            # the lobe -- chatter 44 Hz from harmonic 3 at 800 rad/s, 45 dB over the
            # noise, was held so for three analyses (94 ms)
            indicator_used = max(min(indicator_used, s.threshold_db - 1e-9), s.release_db)
        # what is heard: the line when the indicator reaches its threshold, else a period
        # doubling when its harmonic has risen enough, else what the episode was decided on
        if indicator_used >= s.threshold_db:
            kind = LINE
        elif rise is not None and rise >= s.flip_rise_db:
            kind = PERIOD_DOUBLING
        else:
            kind = self._episode_kind if self.chatter else LINE
        if kind == PERIOD_DOUBLING and flip_hz is None:     # held, but no longer watched
            kind = LINE
        if self.chatter and kind == LINE and indicator_used < s.release_db \
                and self._blind_to_episode(t, need):
            # the episode's line is where this analysis cannot see: no evidence it ended
            # (the hysteresis band: the release timer restarts)
            indicator_used = s.release_db
        # (a timer that a post-step line, unchecked for a ringing, started is no evidence
        # for a period doubling)
        if kind == PERIOD_DOUBLING:
            self._drop_post_timer()
        self._decide(t, indicator_used, flip_hz if kind == PERIOD_DOUBLING else peak, speed, rise,
                     kind, final=not post)
        if post:
            self._post_since = self._above_since
        elif self.chatter and kind == LINE and indicator >= s.release_db:
            self._episode_hz, self._episode_seen_s = peak, t
        note = self._step_text(seg, post) if post else ""
        return self._publish(t, speed, indicator, peak, from_model, modulation_hz, flip, kind,
                             ringing=ringing, note=note)

    def _drop_post_timer(self) -> None:
        """A minimum-duration timer that an analysis of the samples since a step alone
        started on its line (unchecked for a ringing) is no evidence for a period doubling:
        that starts its own."""
        if self._above_since is not None and self._above_since == self._post_since:
            self._above_since = None

    def _since_step(self, t: float) -> float:
        """Whole samples from the latest step (``_step_at``) to t (inf: none noted).
        (Both are whole samples / fs in floating point: a segment after the step could
        come out a few 1e-17 s short of it, and the analysis waited a hop more.)"""
        if not math.isfinite(self._step_at):
            return math.inf
        return round((t - self._step_at) * self.settings.sample_rate_hz)

    def _segment_after_step(self, t: float, seg: int) -> bool:
        """A whole ``seg``-sample segment ending at t lies after the latest step (up to
        ``STEP_EDGE_SAMPLES`` before its bound)."""
        return self._since_step(t) + STEP_EDGE_SAMPLES >= seg

    def _post_step_samples(self, t: float, speed: float) -> int:
        """Samples since the step (``_step_at``) when at least ``POST_STEP_REVOLUTIONS``
        revolutions, ``min_segment_s`` and 256 samples lie after it, else 0 (called while
        no whole segment does: :meth:`_segment_after_step`).  Such an analysis decides
        nothing: the ringing check needs three blocks of half a segment (a segment after
        the step) to tell a stable mode the step rang -- up to 56 dB over the noise in
        these analyses in the benchmark's ringing steps under a ripple -- from chatter.  (With the minimum duration at 0 instead, the first
        analysis after a step's wait decided such a ringing as chatter: 2 false alarms in
        118 ringing steps, a 33 dB line at 1112 rad/s.)"""
        fs = self.settings.sample_rate_hz
        n = self._since_step(t)
        f = speed / (2 * math.pi)
        least = max(POST_STEP_REVOLUTIONS * fs / f, self.settings.min_segment_s * fs, 256)
        return n if n >= least else 0

    def _blind_to_episode(self, t: float, need: int) -> bool:
        """True when the episode's line (``_episode_hz``, seen within
        ``BLIND_HOLD_WINDOWS`` windows of ``need`` samples before t) lies where the short
        analysis could not listen: inside the comb of its spectrum.  (The fine analysis
        is no evidence either: it is refreshed once a segment and kept in between, so its
        value can be older than the line.)"""
        if self._episode_hz is None or self._short_free is None:
            return False
        if t - self._episode_seen_s > BLIND_HOLD_WINDOWS * need / self.settings.sample_rate_hz:
            return False
        freqs, free = self._short_free
        return not bool(free[int(np.argmin(np.abs(freqs - self._episode_hz)))])

    def _ringing(self, t: float, peak: float, speed: float, seg: int) -> str | None:
        """Within ``RING_WATCH_S`` of a forced-level step: a text when the line at ``peak``
        decays -- its power at ``peak`` in blocks after the step (Kaiser, long enough to
        hold the nearest spindle harmonic off its main lobe, at least half a segment;
        ending at t and at earlier analyses since the step, 12-24 spread over that time:
        :func:`ring_block_ends`; three or more) falls faster than
        ``RING_DECAY_PER_S`` (:func:`ring_verdict`): a stable mode ringing, not chatter.
        With fewer than ``RING_MIN_BLOCKS`` blocks, a line that does not grow at
        ``RING_DECAY_PER_S`` is not told yet, and one whose decay since this step was told
        stays a ringing while it does not grow: texts too (held undecided).  Else None."""
        s = self.settings
        fs = s.sample_rate_hz
        if not math.isfinite(self._step_at) or t - self._step_at > RING_WATCH_S:
            return None
        f_spin = speed / (2 * math.pi)
        off = abs(peak - round(peak / f_spin) * f_spin)
        block = int(max(seg // 2, 256, math.ceil(3.5 * fs / max(off, 1e-3))))
        # with the harmonic removal the short analysis hears a line closer to a harmonic
        # than such a block can wait for (a mode ringing 17 Hz from harmonic 2 at 1112
        # rad/s needs 206 ms): each block then loses its harmonics first (harmonics.py),
        # and half a segment is enough
        removal = s.harmonic_removal and block > max(seg // 2, 256)
        if removal:
            block = int(max(seg // 2, 256))
        hop = max(64, seg // 4)
        # (samples since the step: a whole segment's analysis can start STEP_EDGE_SAMPLES
        # before it, and so can its blocks)
        span = min(self._since_step(t) + STEP_EDGE_SAMPLES, len(self.ring))
        if span - block < 2 * hop:
            # three blocks at least.  (With the defaults the first analysis with a whole
            # segment after the step has them; with harmonic_removal off a line a few Hz from
            # a harmonic needs blocks of up to a second, and holding it would deafen the
            # detector there for RING_WATCH_S after every step)
            return None
        back = ring_block_ends(self.ring.total, hop, span - block)
        x = self.ring.last(block + int(back[0]))
        w = kaiser_window(block)
        e = np.exp(-2j * math.pi * peak / fs * np.arange(block))
        lv = []
        k_max = int(s.max_frequency_fraction * fs / f_spin)
        kept = {}
        for o in back:
            b = x[back[0] - o:back[0] - o + block]
            b = b - b.mean()
            if removal:
                # (a block an earlier analysis cleaned -- the same samples -- is taken as it
                # was: all but the newest, mostly; 0.7 ms each at 2427 rad/s, up to 24 a
                # check.  As for residual_spectrum's segments, the frequency refined from
                # the block does not depend on the reading it started from, within the
                # tolerance, so a newer reading does not clean it again)
                key = (self.ring.epoch, self.ring.total - int(o), block, k_max)
                clean = self._ring_blocks.get(key)
                if clean is None:
                    f_b = spindle_frequency_hz(b, fs, f_spin, s.speed_tolerance, k_max)
                    clean = remove_harmonics(b, fs, f_b, k_max)[0]
                kept[key] = b = clean
            lv.append(10 * math.log10(max(abs(np.dot(w * b, e)) ** 2, 1e-300)))
        self._ring_blocks = kept
        told = self._ring_told
        verdict, rate = ring_verdict(
            t - back / fs, np.array(lv),
            told is not None and told[0] == self._step_at and abs(told[1] - peak) <= RING_SAME_HZ,
            lambda: _pencil_decay(self.ring.last(span), fs, peak))
        if verdict == EARLY:
            return (f"the line at {peak:.0f} Hz is not growing since the depth step: too early "
                    f"to tell a stable mode ringing from chatter ({back.size} of "
                    f"{RING_MIN_BLOCKS} blocks)")
        if verdict == STILL:
            return (f"the line at {peak:.0f} Hz decayed after the depth step and is not "
                    f"growing: still a stable mode ringing, not chatter")
        if verdict is None:
            return None
        self._ring_told = (self._step_at, peak)
        return (f"the line at {peak:.0f} Hz decays at {rate:.1f} 1/s since the "
                f"depth step: a stable mode ringing, not chatter")

    def _step_text(self, seg: int, post: int = 0) -> str:
        """Why the line waits after a step (``post``: the samples since it, listened to
        alone)."""
        fs = self.settings.sample_rate_hz
        wait = (f"heard in the {post / fs * 1e3:.0f} ms since it alone, decided once "
                f"{seg / fs * 1e3:.0f} ms lie after it") if post else \
            f"waiting for {seg / fs * 1e3:.0f} ms of steady cutting after it"
        cause = ("the spindle speed changing (its harmonics sweep through the modes) or a "
                 "depth or engagement step") if self._step_while_ramp else \
            "a depth or engagement step"
        if self._step_leak is not None:
            return (f"a strong forced line stepped inside the window (its leakage "
                    f"{self._step_leak:.0f} dB over the noise beside it: {cause}): {wait}")
        return f"forced vibration stepped ({self._step_db:.1f} dB inside the window: {cause}): {wait}"

    def _publish(self, t: float, speed: float, indicator: float | None, peak: float | None,
                 from_model: bool, modulation_hz: float | None, flip, kind: str,
                 waiting: str = "", ringing: str | None = None, note: str = "") -> Detection:
        """The state after a decision: ``indicator``/``peak`` the line's (None while the
        line waits after a step, ``waiting`` saying why), ``flip`` the half-tooth rise,
        ``note`` a clause after the line's."""
        s = self.settings
        rise, flip_hz, flip_k = flip if flip is not None else (None, None, None)
        by_flip = kind == PERIOD_DOUBLING
        parts = []
        if indicator is not None and peak is None:
            parts.append(f"no line outside the sidebands +-{modulation_hz:.0f} Hz about the "
                         f"spindle harmonics (spindle speed ripple, ignored): the noise floor, "
                         f"{indicator:.1f} dB in {s.reference_bandwidth_hz:g} Hz (threshold "
                         f"{s.threshold_db:g} dB)")
        elif indicator is not None:
            parts.append(f"line at {peak:.0f} Hz, {indicator:.1f} dB over the noise in "
                         f"{s.reference_bandwidth_hz:g} Hz (threshold {s.threshold_db:g} dB)"
                         + (f"; sidebands +-{modulation_hz:.0f} Hz about the spindle harmonics "
                            f"ignored (spindle speed ripple)" if modulation_hz else ""))
        else:
            parts.append(f"line: {waiting}")
        if note:
            parts.append(note)
        if ringing:
            parts.append(ringing)
        if rise is not None and (by_flip or rise >= s.flip_release_db):
            odd = 2 * flip_k // s.teeth
            doubling = (f"period doubling: spindle harmonic {flip_k} ({flip_hz:.0f} Hz, "
                        f"{'' if odd == 1 else f'{odd} x '}half the tooth-passing frequency) "
                        f"{rise:.1f} dB over the level the stable cut gives there (threshold "
                        f"{s.flip_rise_db:g} dB)")
            parts.insert(0 if by_flip else 1, doubling)
        heard = flip_hz if by_flip else (peak if peak is not None else self._episode_hz)
        loud = (indicator is not None and indicator >= s.threshold_db and not ringing) or \
            (rise is not None and rise >= s.flip_rise_db)
        self.state = Detection(
            t_s=t, status=CHATTER if self.chatter else CLEAN, chatter=self.chatter,
            indicator_db=indicator, threshold_db=s.threshold_db, release_db=s.release_db,
            chatter_frequency_hz=heard if (self.chatter or loud) else None,
            onset_s=self.onset_s, spindle_speed_rad_s=speed, reason="; ".join(parts),
            listening_from_model=from_model, gaps=self.clock.gaps, flip_rise_db=rise, kind=kind)
        return self.state

    def _half_tooth(self, t: float, speed: float, block: int, predicted: np.ndarray):
        """(:func:`.spectrum.half_tooth_levels`, their peak frequencies Hz) in the newest
        half segment (8 revolutions with the defaults: the harmonics stay 8 bins apart,
        and a growing line is seen sooner than in the 24-revolution window), in the
        listening bands; None for an odd S, with the watch off, or with too little data.
        Also keeps the tooth-passing harmonics' levels in that half segment (any S) for
        :meth:`_abrupt_step`."""
        s = self.settings
        fs = s.sample_rate_hz
        if len(self.ring) < block:
            return None
        lo, hi = self._speed_range(t - block / fs, t)
        freqs, psds = segment_psds(self.ring.last(block), fs, block, 1)
        psd = psds[0]
        f_max = s.max_frequency_fraction * fs
        f_lo = lo / (2 * math.pi) * (1 - s.speed_tolerance)
        f_min = max(s.min_frequency_hz, 0.5 * f_lo)
        comb = harmonic_comb(freqs, psd, max(f_lo, 1e-9), hi / (2 * math.pi) * (1 + s.speed_tolerance),
                             f_min_hz=f_min, f_max_hz=f_max)
        # the tooth-passing harmonics' levels in this half segment, for the abrupt-step look
        # (the strong forced lines: a median over every harmonic follows the noise in
        # 8-revolution blocks, a total follows a chatter line inside one harmonic's lobe)
        # -- those standing ABRUPT_LINE_DB over the noise in their lobe
        free = ~comb.mask
        floor = noise_floor(psd, free)
        if int(free.sum()) < MIN_FREE_BINS and self._short_floor is not None:
            # 8 bins between harmonics: with every harmonic strong (uneven teeth) the comb
            # leaves no bin; the window's floor (a density, unit^2 / Hz) holds here too
            floor = np.maximum(np.interp(freqs, *self._short_floor), 1e-300)
        tooth = (comb.orders <= comb.harmonics_hz.size) & (comb.orders % s.teeth == 0)
        power, noise = lobe_sums(psd, comb.lobes[tooth]), lobe_sums(floor, comb.lobes[tooth])
        strong = power >= noise * 10 ** (ABRUPT_LINE_DB / 10)
        self._forced_looks.append((t, dict(zip(comb.orders[tooth][strong].tolist(),
                                               (10 * np.log10(power[strong])).tolist()))))
        del self._forced_looks[:-8]
        if s.flip_rise_db <= 0 or s.teeth % 2:
            return None
        listen, _ = listening_mask(freqs, predicted, s.band_fraction, f_min, f_max)
        h = half_tooth_levels(psd, floor, comb, s.teeth, use=listen)
        return None if h is None else (h, [peak_frequency(freqs, psd, int(b)) for b in h.peak_bins])

    def _abrupt_step(self, t: float, block_s: float) -> float | None:
        """The median change (dB) of the tooth-passing harmonics' levels from the half
        segment before to the newest, when the one before agreed with its own predecessor
        (non-overlapping; all three looked at): a step of the depth shows here within half
        a segment, before the window's check (:func:`.spectrum.forced_step_db`, harmonics
        40 dB over the floor) sees it and before the ringing it starts can be decided on."""
        looks = self._forced_looks
        if len(looks) < 3:
            return None
        got = [looks[-1][1]]
        for w in (t - block_s, t - 2 * block_s):
            ti, v = min(looks, key=lambda lv: abs(lv[0] - w))
            if abs(ti - w) > 0.3 * block_s:
                return None
            got.append(v)
        ks = [k for k in got[0] if k in got[1] and k in got[2]]
        if not ks:
            return None
        # the median change, and (an engagement step reshapes the lines: some rise, some
        # fall, and the median may not move) the median of the changes' sizes
        d_new = np.array([got[0][k] - got[1][k] for k in ks])
        d_old = np.array([got[1][k] - got[2][k] for k in ks])
        new = max(abs(float(median(d_new))), float(median(np.abs(d_new))))
        old = max(abs(float(median(d_old))), float(median(np.abs(d_old))))
        # (only while the jump is in the newest half segment and the two before agree:
        # noted once, not again as the step passes through the older ones)
        if old > 0.5 * ABRUPT_STEP_DB:
            return None
        return new
    def _flip_rise(self, t: float, speed: float, need: int, half, block: int = 0,
                   pending: bool = False):
        """(rise dB, Hz, order) of the half-tooth harmonic that stands most over what the
        stable cut gives there (period doubling with an even S; module docstring), or
        None (odd S, off, speed not steady).

        Per harmonic k, its power P over the larger of (a) the baseline -- the lowest
        P / reference since the speed settled, the reference being its neighbours'
        power (``HalfToothLevels.neighbours``, chosen with the baseline), carried through
        depth and engagement steps -- times today's reference and (b) ``FLIP_NOISE_DB``
        over the noise in its lobe (a harmonic at the noise is not measured: its ratio
        would follow the noise, not the cut).  Only measurable looks (over (b)) enter
        (a), as the geometric mean of two consecutive ones agreeing within
        ``FLIP_AGREE_DB``, the first such pair at most at the ratio (b) allowed at the
        earlier looks; a look with a reference under ``FLIP_REF_DB`` is skipped."""
        s = self.settings
        usable = half is not None and self._steady(t - need / s.sample_rate_hz, t)
        moved = self._flip_speed is not None and \
            abs(speed - self._flip_speed) > 2.5 * s.speed_tolerance * speed
        if not usable or moved:                  # a new baseline from the next steady look
            self._flip_base, self._flip_bound, self._flip_ref, self._flip_last = {}, {}, {}, {}
            self._flip_rise_was = {}
            self._flip_speed = self._flip_shape = self._flip_prev_shape = None
            self._flip_shapes_seen = False
        if not usable:
            return None
        if self._flip_speed is None:
            self._flip_speed = speed
        h, freqs = half
        clamp = 10 ** (FLIP_NOISE_DB / 10)
        f_spin = speed / (2 * math.pi)
        bin_hz = s.sample_rate_hz / max(block, 1)
        # a new engagement (the forced spectrum reshaped and settled): baselines anew
        shape = forced_shape(h, FLIP_SHAPE_LINE_DB)
        prev, self._flip_prev_shape = self._flip_prev_shape, shape
        moves = {} if prev is None else shape_moves(shape, prev)
        step = shape_change_db(shape, prev) if moves else None
        # settled: the forced spectrum as in the look before (when there are lines enough
        # to tell) and no step noted in this half segment; an unsettled look (a step, an
        # engagement change under way) enters no baseline and raises no rise over the
        # latest settled look's
        # (where the shape cannot be compared within a segment of a noted step although
        # looks at this speed have had lines enough -- the step's leakage lifting the
        # floor over them -- it has not settled)
        self._flip_shapes_seen |= len(shape) >= 3
        alike = step <= FLIP_SETTLED_DB if step is not None else \
            not (self._flip_shapes_seen and t - self._step_at <= 2 * block / s.sample_rate_hz)
        settled = alike and not pending and t - block / s.sample_rate_hz > self._step_at
        moved = None if self._flip_shape is None else shape_change_db(shape, self._flip_shape)
        # (or one of the references moved in it: the few lines an engagement change moves
        # most can leave the RMS small -- an arc of 10 -> 60 deg moved harmonic 4's ratio to
        # harmonic 8 by 13 dB under an RMS of 1 dB)
        since = {} if self._flip_shape is None else shape_moves(shape, self._flip_shape)
        refs = {j for orders in self._flip_ref.values() for j in orders}
        anchor = settled and ((moved is not None and moved > FLIP_RESHAPE_DB)
                              or any(abs(since.get(j, 0.0)) > FLIP_RESHAPE_DB for j in refs))
        if anchor:
            self._flip_base, self._flip_bound, self._flip_ref, self._flip_last = {}, {}, {}, {}
            self._flip_shape = shape
            self.flip_reanchors += 1
        best = None
        for k, p, n, f in zip(h.orders.tolist(), h.power.tolist(), h.noise.tolist(), freqs):
            # the reference: the nearest measurable other harmonic on either side, chosen
            # with the baseline and kept with it
            orders = self._flip_ref.get(k) or h.neighbours(k, FLIP_NOISE_DB)
            ref = h.reference(orders, FLIP_REF_DB) if orders else None
            if ref is None:                      # nothing to compare with (band edge)
                for d in (self._flip_base, self._flip_bound, self._flip_ref, self._flip_last,
                          self._flip_rise_was):
                    d.pop(k, None)
                continue
            self._flip_ref[k] = orders
            if not ref > 0:       # a reference drowned (a step's leakage): no look at k
                continue
            ratio = p / ref
            base = self._flip_base.get(k)
            # (and its own reference harmonics kept their place in it)
            calm = settled and all(abs(moves.get(j, 0.0)) <= 2 * FLIP_SETTLED_DB for j in orders)
            if p >= n * clamp:
                # a ratio enters the baseline only when the look before (measurable too)
                # agrees with it: a half segment that holds a depth or engagement step
                # mixes the two cuts' lines with the step's leakage, which lifts the
                # weaker lobes most, and its one ratio is off by up to 10 dB
                last = self._flip_last.get(k)
                self._flip_last[k] = ratio
                if anchor:                           # from this settled look
                    base = self._flip_base[k] = ratio
                elif calm and last is not None \
                        and abs(10 * math.log10(ratio / last)) <= FLIP_AGREE_DB:
                    # the first such pair: at most what the looks under the clamp allowed
                    # (a line growing out of the noise is measured from the clamp, not from
                    # where it was first seen; a depth step lifts the reference as much as
                    # the harmonic)
                    pair = math.sqrt(ratio * last)
                    first = min(pair, self._flip_bound.get(k, math.inf))
                    base = self._flip_base[k] = first if base is None else min(base, pair)
            else:
                self._flip_last.pop(k, None)
                self._flip_bound[k] = min(self._flip_bound.get(k, math.inf), n * clamp / ref)
            if base is not None and self._flip_shape is None:
                self._flip_shape = shape             # the engagement of the baseline
            if base is not None:
                expected = max(n * clamp, base * ref)
            elif p < n * clamp:
                expected = n * clamp
            elif k in self._flip_bound:     # grown out of the noise: from the clamp
                expected = max(n * clamp, self._flip_bound[k] * ref)
            else:                # measurable from its first look, no baseline yet: no rise
                continue
            if abs(f - k * f_spin) > bin_hz + k * f_spin * s.speed_tolerance:
                # the lobe's peak off the harmonic: a line beside it leaking into its lobe
                # (chatter 2.7 bins from harmonic 4 read as a 23 dB rise), not a doubling,
                # which vibrates on the harmonic itself
                continue
            rise = 10 * math.log10(max(p, 1e-300) / max(expected, 1e-300))
            if calm:
                self._flip_rise_was[k] = rise
            elif k in self._flip_rise_was:
                rise = min(rise, self._flip_rise_was[k])
            else:
                continue
            if best is None or rise > best[0]:
                best = (rise, float(f), int(k))
        return best

    def _steady(self, t0: float, t1: float, spread: float = STEADY_SPREAD) -> bool:
        """The speed held still over [t0, t1]: no drift (the readings' means over the two
        halves agree within ``speed_tolerance``) and a spread of at most ``spread`` x that.
        A ripple about a constant speed (a drive's speed loop: 0.1 % at 40 Hz spreads the
        readings over 0.2 %) is steady -- the comb covers its spread --, a ramp is not.  The harmonic removal takes
        ``REMOVAL_STEADY_SPREAD``: with 0.3 % at 40 Hz (0.6 %) it did not run, and 13 of the
        benchmark's 45 chatter cases, all within 3 bins of a harmonic, were missed (9 with
        it); the fine analysis keeps 2.5 x (at 4 x, its 4x longer window heard a ripple
        sideband of harmonic 55 as chatter, 15.5 dB at 6923 Hz, 800 rad/s with 0.3 % at
        80 Hz)."""
        tol = self.settings.speed_tolerance
        lo, hi = self._speed_range(t0, t1)
        if hi - lo <= tol * hi:
            return True
        if hi - lo > spread * tol * hi:
            return False
        mid = 0.5 * (t0 + t1)
        first = self._speed_values(t0, mid, right_closed=False)
        second = self._speed_values(mid, t1)
        if len(first) < 3 or len(second) < 3:
            return False
        return abs(sum(first) / len(first) - sum(second) / len(second)) <= tol * hi

    def _transient(self, step) -> bool:
        """A forced-level step in the window: the lines' median level jumped over
        ``transient_db``, or one line's own step predicts leakage of ``LEAK_DB`` over the
        floor beside it (:func:`.spectrum.forced_step_db`)."""
        lim = self.settings.transient_db
        return lim > 0 and step is not None and (step[0] > lim or
                                                 (len(step) > 2 and step[2] >= LEAK_DB))

    def _note_step(self, t: float, line, seg: int, segments: int) -> None:
        """A forced-level step found in the window of ``segments`` ``seg``-sample segments
        ending at t: no decision from a window that holds it (``_step_at``: the latest
        time it can have happened, ``_step_from`` the earliest).

        :func:`.spectrum.forced_step_db` times the largest jump between two of its
        half-segment blocks (50 % overlap, hop h = a quarter segment) late by a hop: the
        step lies within three hops before that bound.  A later window sees the same
        step again at its start, where that bound is later (800 rad/s: 34 ms after a
        step at 0 from the window ending at 128 ms, 65 ms from the one ending at 159 ms --
        a hop's more wait, with chatter 35 dB over the noise).  A jump at the window's
        start whose span overlaps the noted one is that step: the tighter bound holds.
        Any other is a step of its own (a change that goes on -- a ramp, harmonics
        sweeping through a mode -- shows in a window's newest blocks and moves the bound
        on)."""
        fs = self.settings.sample_rate_hz
        step_db, ago_samples = line[3][:2]
        hop = max(16, seg // 2) // 2
        latest = t - ago_samples / fs
        earliest = latest - 3 * hop / fs
        at_start = earliest <= t - (window_samples(seg, segments) - 0.5 * hop) / fs
        before = self._step_at
        if at_start and earliest <= self._step_at and latest >= self._step_from:
            self._step_at = min(self._step_at, latest)
            self._step_from = max(self._step_from, earliest)
        elif latest > self._step_at:
            self._step_at, self._step_from = latest, earliest
        self._step_db = step_db
        leak = line[3][2] if len(line[3]) > 2 else None
        # (noted for one line's leakage rather than for the lines' median level)
        self._step_leak = leak if leak is not None and leak >= LEAK_DB \
            and not step_db > self.settings.transient_db else None
        # (while the speed changes, the harmonics sweep through the modes: their levels
        # change without any depth or engagement step, and the status says so)
        speed = self.latest_speed()
        span = self.settings.needed_s(speed) if speed else 0.0
        self._step_while_ramp = span > 0 and not self._steady(t - span, t)
        if self._step_at > before:
            self._above_since = self._below_since = None
        self._fine = None

    def _line(self, t: float, speed: float, seg: int, predicted: np.ndarray, segments: int,
              keep: bool, step_check: bool = True):
        """(indicator dB, peak Hz, listening from the model, forced-level step, ripple
        offset Hz or None) of the strongest non-synchronous line in the window of
        ``segments`` ``seg``-sample segments ending at t -- the step is
        :func:`.spectrum.forced_step_db`'s (dB, samples ago) or None (not checked, or
        no strong harmonic); None if the comb leaves nothing to listen to."""
        s = self.settings
        fs = s.sample_rate_hz
        need = window_samples(seg, segments)
        lo, hi = self._speed_range(t - need / fs, t)
        f_lo = lo / (2 * math.pi) * (1 - s.speed_tolerance)
        f_hi = hi / (2 * math.pi) * (1 + s.speed_tolerance)
        x = self.ring.last(need)
        freqs, psds = segment_psds(x, fs, seg, segments)
        psd = psds.mean(axis=0)
        f_max = s.max_frequency_fraction * fs
        f_min = max(s.min_frequency_hz, 0.5 * f_lo)
        comb = harmonic_comb(freqs, psd, max(f_lo, 1e-9), f_hi, f_min_hz=f_min, f_max_hz=f_max)
        free = ~comb.mask
        floor = noise_floor(psd, free)
        if step_check:                 # (the short window's: the half-tooth looks' fallback)
            self._short_floor = (freqs, floor)
        k = None                     # the strong harmonics' orders the step check follows
        if step_check and s.transient_db > 0:
            k = comb.orders[strong_harmonics(psd, comb.lobes, floor)]
            if s.teeth % 2 == 0 and s.flip_rise_db > 0:
                # (not the half-tooth harmonics: a period doubling grows there, which is
                # chatter for the half-tooth watch, not a depth step)
                k = k[k % s.teeth != s.teeth // 2]
            if k.size:
                self._strong_orders = (k, t)
            elif self._strong_orders is not None \
                    and t - self._strong_orders[1] <= (need + seg) / fs:
                # a step's leakage can lift the floor of the window that holds it so far
                # that no harmonic stands 40 dB over it: those of the window before
                # (an engagement step of 1.5 dB was decided as chatter so) -- only while
                # a window can still hold that step: lines that stay weak after it (the
                # depth went down) are noise-level, and their median level's scatter
                # (0.5-3 dB) would read as steps for ever after
                k = self._strong_orders[0]
                k = k[k <= comb.orders.max(initial=0)]
        listen, from_model = listening_mask(freqs, predicted, s.band_fraction, f_min, f_max)
        # where to listen: with ``harmonic_removal`` the short analysis listens in the
        # spectrum with the harmonics removed (harmonics.py), whose comb claims only what
        # the fit left of each -- chatter within a few bins of a harmonic stands clear there;
        # the fine analysis in the masked spectrum (over its long segments an arc ramp's
        # phase drift of the high harmonics is what no fit at k f takes)
        lines_psd, lines_free, lines_floor = psd, free, floor
        mod_psd, mod_floor = psd, floor      # where a candidate is tested as a ripple sideband
        # (only while the speed holds still: a ramp sweeps every harmonic through bins
        # within a segment, which no fixed-frequency fit takes -- the masked comb covers
        # the sweep; a ramp of 2300 rad/s^2 left leftovers decided as chatter)
        if s.harmonic_removal and step_check \
                and self._steady(t - need / fs, t, REMOVAL_STEADY_SPREAD):
            f_mid = 0.25 * (lo + hi) / math.pi
            res = residual_spectrum(x, fs, seg, segments, f_mid,
                                    max(f_hi / f_mid - 1.0, 1.0 - f_lo / f_mid), f_min, f_max,
                                    cache=self._residuals, end=(self.clock.gaps, self.ring.total),
                                    spread_hz=0.25 * (hi - lo) / math.pi)
        else:
            res = None
        if res is not None and res.ok:
            # (around a strong line -- its fitted power 40 dB or more over the floor -- the
            # masked comb's own claim stays: a line stepping or reshaping inside a segment
            # leaves what no fit of constant amplitudes takes, and the step guard is tuned to
            # the masked comb; the gain is beside the weak and absent harmonics)
            strong_run = _runs_holding(comb.mask, res.centre_bins[
                res.line_psd >= 10 ** (STRONG_LINE_DB / 10) * np.interp(
                    res.centre_bins, np.arange(floor.size), floor)])
            lines_free = ~res.mask & ~strong_run
            lines_psd, lines_floor = res.psd, noise_floor(res.psd, lines_free)
            # (a ripple's sidebands a few bins from their carrier are free here, but sit
            # in the carrier's main lobe as measured: they are tested in the residual with
            # the carriers put back as one-bin lines -- 0.3 % at 80 Hz, 2744 rad/s: the
            # -80 Hz sideband of the 6987 Hz tooth-passing line, 16 dB, was heard so)
            mod_psd, mod_floor = res.with_lines(), res.floor
        if step_check:
            self._short_free = (freqs, lines_free)
        cand = listen & lines_free
        if not cand.any():
            return None
        ratio = np.where(cand, lines_psd / lines_floor, 0.0)
        i = int(np.argmax(ratio))
        reference_db = 10.0 * math.log10(seg / fs * s.reference_bandwidth_hz)
        modulation_hz = None
        if s.modulation_check:
            # a line that is a speed-ripple sideband of the harmonics is forced, not chatter
            # (spectrum.modulation_offset); up to 6 families, only while it would count
            for _ in range(6):
                if 10.0 * math.log10(max(ratio[i], 1e-30)) - reference_db < s.release_db:
                    break
                mod = modulation_offset(mod_psd, mod_floor, comb, i)
                if mod is None:
                    break
                modulation_hz = mod.offset_bins * float(freqs[1] - freqs[0])
                ratio[modulation_mask(mod_psd, mod_floor, comb, mod)] = 0.0
                i = int(np.argmax(ratio))
        if modulation_hz is not None and ratio[i] <= 0.0:
            # every candidate was taken out as a ripple's sideband: no line outside them
            # (the indicator is the noise floor's own level, ratio 1; there is no peak) --
            # it read "line at 0 Hz, -301.2 dB over the noise" in a short post-step window
            indicator, peak = -reference_db, None
        else:
            indicator = 10.0 * math.log10(max(ratio[i], 1e-30)) - reference_db
            peak = peak_frequency(freqs, lines_psd, i)
        step = None
        if k is not None:
            # (a candidate that could count brings its family of lines beside whole
            # residue classes of harmonics: they stay out of the median level)
            # -- only while no noted step lies in the window: a step's own leakage (its
            # spectrum falls as 1/f) can be the candidate, and its family then sits beside
            # the tooth-passing lines, which show the step best
            avoid = chatter_family_hz(peak, s.teeth * 0.5 * (f_lo + f_hi), f_max) \
                if indicator >= s.release_db and self._step_at < t - need / fs else None
            step = forced_step_db(x, fs, seg, segments, k * f_lo, k * f_hi, floor=(freqs, floor),
                                  avoid_hz=avoid, history=self.ring.last(min(len(self.ring), 2 * need)))
        if keep:
            f_nom = speed / (2 * math.pi)
            harm = f_nom * np.arange(1, int(f_max // f_nom) + 1)
            self.spectrum = Spectrum(
                t_s=t, freqs_hz=freqs, psd=psd, floor=floor, comb=comb.mask, listen=listen,
                harmonics_hz=harm, tooth_harmonics_hz=harm[s.teeth - 1::s.teeth],
                predicted_hz=predicted, peak_hz=peak, indicator_db=indicator,
                reference_db=reference_db, lines_psd=lines_psd, lines_floor=lines_floor,
                lines_free=lines_free)
        return indicator, peak, from_model, step, modulation_hz

    def _decide(self, t: float, indicator: float, peak: float, speed: float,
                rise: float | None = None, heard: str = LINE, final: bool = True) -> None:
        """Hysteresis and minimum duration.  Above: the indicator at or over
        ``threshold_db``, or the half-tooth rise at or over ``flip_rise_db``; below: the
        indicator under ``release_db`` and the rise (when watched) under ``flip_release_db``."""
        s = self.settings
        hold = s.min_duration(speed)
        flip_up = rise is not None and rise >= s.flip_rise_db
        flip_down = rise is None or rise < s.flip_release_db
        if indicator >= s.threshold_db or flip_up:
            self._below_since = None
            if self._above_since is None:
                self._above_since = t
        elif indicator < s.release_db and flip_down:
            self._above_since = None
            if self._below_since is None:
                self._below_since = t
        else:   # inside the hysteresis band: neither timer runs
            if self.chatter:
                self._below_since = None
            else:
                self._above_since = None
        # (analysis times are sample-exact but computed in floating point: an indicator
        # over the threshold at t and at t + hold has stayed there for hold, though the
        # difference may come out a few 1e-17 s short -- which cost a whole hop, 10 ms,
        # wherever the hop equals the minimum duration: above 2513 rad/s, where both are
        # 10 ms; so whole samples are compared)
        fs = s.sample_rate_hz
        hold_samples = math.ceil(hold * fs - 1e-6)

        def held(since: float | None) -> bool:
            return since is not None and round((t - since) * fs) >= hold_samples
        if not final:
            return
        if not self.chatter and held(self._above_since):
            self.chatter = True
            self.onset_s = t
            self._episode_kind = heard
            self.events.append(Event("onset", t, peak,
                                     indicator if math.isfinite(indicator) else None, speed, heard))
        elif self.chatter and held(self._below_since):
            self.chatter = False
            self.onset_s = None
            self._episode_hz = None
            self._cleared_at = t
            self.events.append(Event("cleared", t, None,
                                     indicator if math.isfinite(indicator) else None, speed))

    # ------------------------------------------------------------------ offline helper
    def first_onset(self) -> Event | None:
        return next((e for e in self.events if e.kind == "onset"), None)


def _runs_holding(mask: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """The runs of True bins of ``mask`` that hold one of the ``centres`` (bins)."""
    out = np.zeros(mask.size, dtype=bool)
    if not mask.any() or centres.size == 0:
        return out
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]     # [start, end)
    c = np.round(centres).astype(int)
    c = c[(c >= 0) & (c < mask.size)]
    run = np.searchsorted(starts, c, side="right") - 1
    hold = (run >= 0) & (c < ends[np.maximum(run, 0)])
    for r in np.unique(run[hold]):
        out[starts[r]:ends[r]] = True
    return out


def detect_signal(x: np.ndarray, settings: DetectorSettings, speed_rad_s,
                  frequencies: ChatterFrequencies | None = None, chunk: int = 1024,
                  speed_times_s: np.ndarray | None = None) -> ChatterDetector:
    """Run a detector over a whole signal (offline).  ``speed_rad_s`` is a constant
    or an array of readings at ``speed_times_s`` (s from the first sample)."""
    det = ChatterDetector(settings, frequencies, keep_spectrum=False)
    return feed_signal(det, x, speed_rad_s, chunk, speed_times_s)


def feed_signal(det: ChatterDetector, x: np.ndarray, speed_rad_s, chunk: int = 1024,
                speed_times_s: np.ndarray | None = None) -> ChatterDetector:
    """Feed a whole signal to ``det`` in ``chunk``-sample chunks, each speed reading
    before the chunk that ends at or after its time (see :func:`detect_signal`)."""
    fs = det.settings.sample_rate_hz
    x = np.asarray(x, dtype=float).ravel()
    if speed_times_s is None:
        det.set_speed(float(speed_rad_s), 0.0)
        for i in range(0, x.size, chunk):
            det.add_chunk(x[i:i + chunk], t_end_s=min(i + chunk, x.size) / fs)
        return det
    speeds = np.asarray(speed_rad_s, dtype=float)
    times = np.asarray(speed_times_s, dtype=float)
    k = 0
    for i in range(0, x.size, chunk):
        t_end = min(i + chunk, x.size) / fs
        while k < times.size and times[k] <= t_end:
            det.set_speed(float(speeds[k]), float(times[k]))
            k += 1
        det.add_chunk(x[i:i + chunk], t_end_s=t_end)
    return det


__all__ = ["DetectorSettings", "Detection", "Spectrum", "Event", "ChatterDetector",
           "detect_signal", "feed_signal", "WAITING", "CLEAN", "CHATTER"]
