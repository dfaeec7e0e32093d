partial model DeltaRobotBase
  "Delta robot (PHYSICS.md §1): geometry and mass parameters, plant effects, ports and the kinematics both plant models share"
  // ---- Geometry and masses (paper Table 1, corrected) ----
  // min/max become the FMU's declared ranges; importers (our master among them) refuse values
  // outside them before a run instead of letting the integration diverge. Modelica's min is
  // inclusive: where the physics needs a strict "> 0" the bound is the smallest sensible value.
  parameter Real sB(unit="m", min=0) = 0.415 "Base equilateral-triangle side";
  parameter Real sP(unit="m", min=0) = 0.086 "Platform equilateral-triangle side";
  parameter Real L(unit="m", min=0) = 0.150 "Upper-arm length";
  parameter Real l(unit="m", min=0) = 0.300 "Forearm (parallelogram) length";
  parameter Real mn(unit="kg", min=0) = 0.1873 "Moving-platform mass";
  parameter Real mab(unit="kg", min=0) = 0.0531 "Mass of one forearm (parallelogram)";
  parameter Real mb(unit="kg", min=0) = 0.088 "Mass of one upper arm";
  parameter Real mc(unit="kg", min=0) = 0 "Elbow point mass";
  parameter Real g(unit="m/s2", min=0) = 9.81 "Gravitational acceleration, along -z of the base frame";
  // ---- Plant effects (paper-faithful defaults switch them off) ----
  // Tunable: an importer may change them between communication steps (Co-Simulation) or in event
  // mode (Model Exchange). They enter the equations only as coefficients; geometry, theta0 and omega0 stay
  // fixed (a new length mid-run would break the loop constraints; start values act only at t0).
  parameter Real payload(unit="kg", min=0) = 0 "Payload mass carried by the platform"
    annotation(__DeltaCosim(tunable = true));
  parameter Real bv(unit="N.m.s/rad", min=0) = 0 "Viscous joint friction coefficient"
    annotation(__DeltaCosim(tunable = true));
  parameter Real tau_c(unit="N.m", min=0) = 0 "Coulomb joint friction torque"
    annotation(__DeltaCosim(tunable = true));
  // omega_s must be > 0: at rest tanh(omega/0) is 0/0. 1e-6 rad/s stands in for the strict bound;
  // far below any speed the sensors resolve, the tanh is already a sign function there.
  parameter Real omega_s(unit="rad/s", min=1e-6) = 0.01 "Smoothing speed of the Coulomb friction, tau_c*tanh(omega/omega_s)"
    annotation(__DeltaCosim(tunable = true));
  parameter Real Jm(unit="kg.m2", min=0) = 0 "Motor rotor inertia (seen through the gear ratio N)"
    annotation(__DeltaCosim(tunable = true));
  // A gear ratio is > 0; 1e-3 (a 1000-fold step-up, which no drive of an arm has) stands in for
  // the strict bound. (N enters only as N^2*Jm, so smaller values would not break the equations.)
  parameter Real N(unit="1", min=1e-3) = 1 "Gear ratio between motor and upper arm"
    annotation(__DeltaCosim(tunable = true));
  parameter Real tau_max(unit="N.m", min=0) = 0 "Torque saturation limit |tau| <= tau_max; 0 switches saturation off"
    annotation(__DeltaCosim(tunable = true));
  parameter Real theta0[3](each unit="rad") = {0.5, 0.5, 0.5} "Joint start angles; the platform pose follows by forward kinematics";
  // Not tunable, like theta0: a start value acts only at initialization.
  parameter Real omega0[3](each unit="rad/s") = {0, 0, 0} "Joint start velocities; the platform velocity follows by the velocity kinematics";
  // ---- Ports ----
  input Real tau[3](each unit="N.m") "Joint torques commanded by the controller";
  output Real theta[3](each unit="rad") "Joint angles, from the base plane, positive downward";
  output Real omega[3](each unit="rad/s") "Joint angular velocities";
  output Real p[3](each unit="m") "Platform centre position in the base frame";
  output Real v[3](each unit="m/s") "Platform centre velocity in the base frame";
protected
  constant Real ux[3] = {0, sqrt(3)/2, -sqrt(3)/2} "x components of the legs' in-plane unit vectors u_i";
  constant Real uy[3] = {-1, 1/2, 1/2} "y components of the legs' in-plane unit vectors u_i";
  Real Lv[3,3](each unit="m") "Upper-arm vectors L_i (row i)";
  Real dv[3,3](each unit="m") "dL_i/dtheta_i (row i)";
  Real lv[3,3](each unit="m") "Forearm vectors l_i = p + P_i - E_i (row i)";
  Real w[3,3](each unit="m/s") "Forearm end-to-end velocities v - d_i*omega_i (row i)";
  Real tau_net[3](each unit="N.m") "Joint torque after saturation, minus friction";
equation
  for i in 1:3 loop
    der(theta[i]) = omega[i];
    Lv[i,1] = L*cos(theta[i])*ux[i];
    Lv[i,2] = L*cos(theta[i])*uy[i];
    Lv[i,3] = -L*sin(theta[i]);
    dv[i,1] = -L*sin(theta[i])*ux[i];
    dv[i,2] = -L*sin(theta[i])*uy[i];
    dv[i,3] = -L*cos(theta[i]);
    // B_i - P_i = (wB - uP)*u_i with wB = sqrt(3)/6*sB and uP = sqrt(3)/3*sP.
    lv[i,1] = p[1] - (sqrt(3)/6*sB - sqrt(3)/3*sP)*ux[i] - Lv[i,1];
    lv[i,2] = p[2] - (sqrt(3)/6*sB - sqrt(3)/3*sP)*uy[i] - Lv[i,2];
    lv[i,3] = p[3] - Lv[i,3];
    w[i,1] = v[1] - dv[i,1]*omega[i];
    w[i,2] = v[2] - dv[i,2]*omega[i];
    w[i,3] = v[3] - dv[i,3]*omega[i];
    tau_net[i] = (if tau_max > 0 then max(-tau_max, min(tau_max, tau[i])) else tau[i])
                 - bv*omega[i] - tau_c*tanh(omega[i]/omega_s);
  end for;
end DeltaRobotBase;
