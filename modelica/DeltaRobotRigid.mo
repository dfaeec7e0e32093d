model DeltaRobotRigid
  "Delta robot plant (PHYSICS.md §4): rigid upper arms, forearms and platform with Baumgarte-stabilised closed-loop constraints"
  extends DeltaRobotBase;
  parameter Real alpha(unit="1/s", min=0) = 50 "Baumgarte constraint stabilisation rate (critically damped)"
    annotation(__DeltaCosim(tunable = true));
  output Real residual(unit="m2") "Constraint residual max_i |Phi_i| = max_i | |l_i|^2 - l^2 |";
protected
  Real lambda[3](each unit="N/m") "Constraint multipliers of Phi_i = |l_i|^2 - l^2";
  Real phi[3](each unit="m2") "Constraint values Phi_i";
  Real dphi[3](each unit="m2/s") "Constraint rates dPhi_i/dt";
equation
  for k in 1:3 loop
    der(p[k]) = v[k];
  end for;
  for i in 1:3 loop
    phi[i] = lv[i,1]^2 + lv[i,2]^2 + lv[i,3]^2 - l^2;
    dphi[i] = 2*(lv[i,1]*w[i,1] + lv[i,2]*w[i,2] + lv[i,3]*w[i,3]);
    // Upper arm i: rod inertia mb*L^2/3, elbow mass, rotor N^2*Jm, and its forearm's share.
    (mb*L^2/3 + mc*L^2 + N^2*Jm + mab*L^2/3)*der(omega[i])
      + mab/6*(dv[i,1]*der(v[1]) + dv[i,2]*der(v[2]) + dv[i,3]*der(v[3]))
      - g*(mb/2 + mc + mab/2)*L*cos(theta[i])
      - 2*lambda[i]*(lv[i,1]*dv[i,1] + lv[i,2]*dv[i,2] + lv[i,3]*dv[i,3]) = tau_net[i];
    // Baumgarte: Phi'' + 2*alpha*Phi' + alpha^2*Phi = 0, Phi'' written out in the accelerations.
    2*(w[i,1]^2 + w[i,2]^2 + w[i,3]^2)
      + 2*(lv[i,1]*(der(v[1]) - dv[i,1]*der(omega[i]) + Lv[i,1]*omega[i]^2)
         + lv[i,2]*(der(v[2]) - dv[i,2]*der(omega[i]) + Lv[i,2]*omega[i]^2)
         + lv[i,3]*(der(v[3]) - dv[i,3]*der(omega[i]) + Lv[i,3]*omega[i]^2))
      + 2*alpha*dphi[i] + alpha^2*phi[i] = 0;
  end for;
  // Platform (+ payload) and the forearms' translational share.
  for k in 1:3 loop
    (mn + payload + mab)*der(v[k])
      + mab/6*(der(omega[1])*dv[1,k] + der(omega[2])*dv[2,k] + der(omega[3])*dv[3,k]
               - omega[1]^2*Lv[1,k] - omega[2]^2*Lv[2,k] - omega[3]^2*Lv[3,k])
      + (if k == 3 then (mn + payload + 3*mab/2)*g else 0)
      + 2*(lambda[1]*lv[1,k] + lambda[2]*lv[2,k] + lambda[3]*lv[3,k]) = 0;
  end for;
  residual = max(abs(phi[1]), max(abs(phi[2]), abs(phi[3])));
initial equation
  // Consistent start from the joint angles and velocities only: p by forward kinematics, v from
  // Phi' = 0 (A*v = B*omega0), so a moving start satisfies the loop constraints to first order too.
  for i in 1:3 loop
    theta[i] = theta0[i];
    omega[i] = omega0[i];
    p[i] = DeltaForwardKinematics(i, sB, sP, L, l, theta0[1], theta0[2], theta0[3]);
    dphi[i] = 0;
  end for;
end DeltaRobotRigid;
