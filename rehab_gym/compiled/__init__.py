"""Compiled (numba) forms of the loops that run at every physics step or control tick.

Each compiled function has a readable reference in the package, and the tests compare
the two: :mod:`~rehab_gym.compiled.static_optimization` solves the problems of
:mod:`rehab_gym.physiology.static_optimization`, :mod:`~rehab_gym.compiled.session_loop`
runs the blocks of :meth:`rehab_gym.session.CoupledSession.run` (device servos, patient
controller and MuJoCo's ``mj_step``) in one call,
:mod:`~rehab_gym.compiled.interval` does the rest of a decision for
:meth:`rehab_gym.session.CoupledSession.run_interval` (the desired path, the patient's
ticks, the armband, the filter and the summary), and
:func:`~rehab_gym.compiled.session_loop.run_interval` runs a whole decision, those parts
and the loop, in one call. :mod:`~rehab_gym.compiled.mujoco_c`
lets compiled code call MuJoCo's C functions on the models and data of the Python
bindings. numba caches the machine code on disk, so only the first use on a machine
compiles (30 to 40 s on a 2-core machine); :mod:`~rehab_gym.compiled.cache` drops a
module's cache when a file it compiles in changes.
"""
