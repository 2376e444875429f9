"""
Pure physics and algorithms: no ROS, no wall clock, no files but the kernels' cache (:mod:`.jit`).

The method is F. Alonge, F. D'Ippolito, A. Sferlazza, "Sensorless Control of Induction-Motor
Drive Based on Robust Kalman Filter and Adaptive Speed Estimation", IEEE Transactions on
Industrial Electronics, vol. 61, no. 3, pp. 1444-1453, March 2014, doi 10.1109/TIE.2013.2257142.
Equation numbers in docstrings are the paper's; ``docs/paper.md section N`` is where this
package says how it reads an equation the paper's text garbles, and why.

Space-vector convention (one for the whole package)
---------------------------------------------------
Amplitude-invariant Clarke transform, stationary alpha-beta frame::

    x_ab = (2/3) (x_a + a x_b + a^2 x_c),   a = exp(j 2 pi / 3)

so the length of a space vector equals the peak of the phase quantity. With it, the torque
constant of eq. (5) is ``k_t = 3 n_p L_m / (2 L_r)`` and the largest voltage vector a two-level
inverter makes in its linear range is ``V_dc / sqrt(3)``. The paper writes ``k_t = 2 p L_m /
(3 L_r)`` and ``V_s,max = 0.866 V_bus``: both follow from the non-normalised transform
(vectors 1.5 times longer), see docs/paper.md section 2. The electrical equations (1)-(4) are
the same in both conventions, so motor parameters do not change; only torque and the limits do.
"""
