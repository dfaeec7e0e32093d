model DeltaRobotLumped
  "Nominal delta robot model as a plant (PHYSICS.md §3): upper arms plus lumped forearm masses, M(theta)*theta'' + C*theta' + G = tau"
  extends DeltaRobotBase;
  parameter Real r(unit="1", min=0, max=1) = 2/3 "Share of a forearm's mass lumped at the elbow (the rest goes to the platform)";
protected
  Real a[3](each unit="m/s2") "Platform acceleration";
  Real mu[3](each unit="N/m") "Forearm forces along l_i that carry the lumped platform mass";
equation
  // The platform is a kinematic function of the joint angles: no constraint drift.
  for k in 1:3 loop
    p[k] = DeltaForwardKinematics(k, sB, sP, L, l, theta[1], theta[2], theta[3]);
  end for;
  for i in 1:3 loop
    // Velocity and acceleration constraints: first and second derivatives of |l_i|^2 = l^2.
    lv[i,1]*w[i,1] + lv[i,2]*w[i,2] + lv[i,3]*w[i,3] = 0;
    w[i,1]^2 + w[i,2]^2 + w[i,3]^2
      + lv[i,1]*(a[1] - dv[i,1]*der(omega[i]) + Lv[i,1]*omega[i]^2)
      + lv[i,2]*(a[2] - dv[i,2]*der(omega[i]) + Lv[i,2]*omega[i]^2)
      + lv[i,3]*(a[3] - dv[i,3]*der(omega[i]) + Lv[i,3]*omega[i]^2) = 0;
    // Ib*theta_i'' + (J^T F)_i - L*g*(mb/2 + mc + r*mab)*cos(theta_i) = tau_i with J^T F = diag(l_i.d_i)*mu.
    (N^2*Jm + L^2*(mb/3 + mc + r*mab))*der(omega[i])
      + mu[i]*(lv[i,1]*dv[i,1] + lv[i,2]*dv[i,2] + lv[i,3]*dv[i,3])
      - L*g*(mb/2 + mc + r*mab)*cos(theta[i]) = tau_net[i];
  end for;
  // F = mnt*(a + g*z) is carried by the forearms: A^T mu = F.
  for k in 1:3 loop
    (mn + payload + 3*(1 - r)*mab)*(a[k] + (if k == 3 then g else 0))
      = mu[1]*lv[1,k] + mu[2]*lv[2,k] + mu[3]*lv[3,k];
  end for;
initial equation
  for i in 1:3 loop
    theta[i] = theta0[i];
    omega[i] = omega0[i];
  end for;
end DeltaRobotLumped;
