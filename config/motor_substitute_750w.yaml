# SUBSTITUTE motor, NOT the paper's Table II (lost in the text extraction of the paper).
# motulator's 2.2 kW benchmark rescaled per unit to 0.75 kW, 230 V, 2 pole pairs, then converted
# from the identifiable set with the paper's rule sigma_r = 2 sigma_s (eqs. 45-48); see
# docs/paper.md section 3. J and f_v are assumptions.
# Per-phase values, amplitude-invariant space vectors. Derived: L_m = 0.2304 H, L_r = 0.2446 H,
# R_r = 2.310 ohm, sigma = 0.0863, k_t = 2.826 N m/(Wb A).
motor:
  label: SUBSTITUTE 750 W, 2 pole pairs (docs/paper.md section 3), not the paper Table II
  R_s: 3.60          # stator resistance (ohm)
  L_s: 0.2375        # stator inductance (H)
  sigma_L_s: 0.0205  # transient stator inductance (H)
  T_r: 0.1059        # rotor time constant (s)
  n_p: 2             # pole pairs
  J: 0.006           # inertia incl. brake (kg m^2), assumption
  f_v: 0.002         # viscous friction (N m s/rad), assumption
