"""Frequency-domain analysis of the continuous controller (imports only core and model).

Modules (import them directly; this package re-exports nothing): ``hosidf`` (DF and HOSIDF of a
reset element, a sequence, the open loop), ``margins`` (DF sensitivity, crossover, phase margin, the
CLI summary), ``tuning`` (Kp for a crossover, the shaping knob a, CgLp's alpha), ``reference`` (the
exact time-domain reference and its FFT), ``arguments`` (argument checks shared by the others).
"""
