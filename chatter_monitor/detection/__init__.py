"""Chatter detection from a vibration or sound signal (no ROS).

Layer: between ``stability/`` and ``monitor/`` -- imports ``model/`` and
``stability/`` only.  Modules:

- :mod:`.buffer`     chunk bookkeeping: sample clock, gaps and dropped chunks
- :mod:`.spectrum`   averaged spectrum, the spindle-harmonic comb, the noise floor
- :mod:`.harmonics`  the spindle harmonics removed: refined spindle frequency,
                     least-squares fit, the residual spectrum and its comb
- :mod:`.listening`  where to listen: the map's predicted chatter frequencies
- :mod:`.detector`   the chatter indicator and decisions (hysteresis, minimum
                     duration, minimum data)
- :mod:`.synthetic`  synthetic sensor signals built on the time-domain simulation
- :mod:`.signalfile` WAV / one-column CSV reading for ``chatter-monitor detect``
"""
