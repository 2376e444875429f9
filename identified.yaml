# imdrive-identify: /tmp/bags/good, window 0.0000..1.0000 s, 12001 samples, residual 1.116 A rms (noise floor 0.03386 A)
# identified (paper symbols, +- one standard error): R_s = 5.47774 +- 1.3 ohm, L_s = 0.211716 +- 0.042 H, sigma_L_s = 0.192585 +- 0.17 H, T_r = 0.0013704 +- 0.0046 s
# derived with sigma_r = 2 sigma_s (eqs. 45-48): L_m = 0.0809464 H, L_r = 0.342486 H, R_r = 249.917 ohm
# WARNING: large standard errors: R_s +-23 %, L_s +-20 %, sigma_L_s +-88 %, T_r +-3.4e+02 % (above 2 %)
# WARNING: the model does not explain the data: residual 1.12 A rms against a measurement noise floor of 0.0339 A (a lagging speed signal, dead time, saturation or sensor errors bias the values)
/**/estimator:
  ros__parameters:
    stator_resistance_ohm: 5.477744999943332
    rotor_resistance_ohm: 249.91736665849132
    stator_inductance_h: 0.21171640590621413
    rotor_inductance_h: 0.3424864508133774
    mutual_inductance_h: 0.08094636099905086
