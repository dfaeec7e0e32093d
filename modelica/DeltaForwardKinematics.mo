function DeltaForwardKinematics
  "Closed-form forward kinematics of the delta robot (PHYSICS.md §2): component k of the platform position, lower solution"
  input Integer k "Component of p to return: 1 = x, 2 = y, 3 = z";
  input Real sB(unit="m") "Base triangle side";
  input Real sP(unit="m") "Platform triangle side";
  input Real L(unit="m") "Upper-arm length";
  input Real l(unit="m") "Forearm length";
  input Real theta1(unit="rad") "Joint angle 1, positive downward";
  input Real theta2(unit="rad") "Joint angle 2, positive downward";
  input Real theta3(unit="rad") "Joint angle 3, positive downward";
  output Real y(unit="m") "Component k of the platform position in the base frame";
protected
  Real e(unit="m") "Radial offset of the virtual sphere centres without the arm";
  Real r1(unit="m"); Real r2(unit="m"); Real r3(unit="m");
  Real x1(unit="m"); Real y1(unit="m"); Real z1(unit="m");
  Real x2(unit="m"); Real y2(unit="m"); Real z2(unit="m");
  Real x3(unit="m"); Real y3(unit="m"); Real z3(unit="m");
  Real ax(unit="m"); Real ay(unit="m"); Real az(unit="m");
  Real bx(unit="m"); Real by(unit="m"); Real bz(unit="m");
  Real nx(unit="m2"); Real ny(unit="m2"); Real nz(unit="m2"); Real nn(unit="m4");
  Real alpha(unit="m2"); Real beta(unit="m2");
  Real p0x(unit="m"); Real p0y(unit="m"); Real p0z(unit="m");
  Real q(unit="m3"); Real c(unit="m2"); Real s(unit="1/m");
algorithm
  // Virtual sphere centres A_i = E_i - P_i; each leg's plane direction u_i is
  // (0, -1), (sqrt(3)/2, 1/2), (-sqrt(3)/2, 1/2) and P_i = uP*u_i, B_i = wB*u_i.
  e := sqrt(3)/6*sB - sqrt(3)/3*sP;
  r1 := e + L*cos(theta1);
  r2 := e + L*cos(theta2);
  r3 := e + L*cos(theta3);
  x1 := 0;               y1 := -r1;     z1 := -L*sin(theta1);
  x2 := sqrt(3)/2*r2;    y2 := r2/2;    z2 := -L*sin(theta2);
  x3 := -sqrt(3)/2*r3;   y3 := r3/2;    z3 := -L*sin(theta3);
  // Subtracting sphere 1 from spheres 2 and 3 gives the planes a.p = alpha, b.p = beta.
  ax := x2 - x1;  ay := y2 - y1;  az := z2 - z1;
  bx := x3 - x1;  by := y3 - y1;  bz := z3 - z1;
  alpha := (x2*x2 + y2*y2 + z2*z2 - x1*x1 - y1*y1 - z1*z1)/2;
  beta := (x3*x3 + y3*y3 + z3*z3 - x1*x1 - y1*y1 - z1*z1)/2;
  // Their intersection line is p0 + s*n with n = a x b.
  nx := ay*bz - az*by;
  ny := az*bx - ax*bz;
  nz := ax*by - ay*bx;
  nn := nx*nx + ny*ny + nz*nz;
  p0x := (alpha*(by*nz - bz*ny) + beta*(ny*az - nz*ay))/nn;
  p0y := (alpha*(bz*nx - bx*nz) + beta*(nz*ax - nx*az))/nn;
  p0z := (alpha*(bx*ny - by*nx) + beta*(nx*ay - ny*ax))/nn;
  // |p0 + s*n - A1|^2 = l^2 is a quadratic in s; the root with s*nz < 0 is the lower one.
  q := nx*(p0x - x1) + ny*(p0y - y1) + nz*(p0z - z1);
  c := (p0x - x1)^2 + (p0y - y1)^2 + (p0z - z1)^2 - l*l;
  s := (-q - (if nz >= 0 then 1 else -1)*sqrt(q*q - nn*c))/nn;
  y := if k == 1 then p0x + s*nx elseif k == 2 then p0y + s*ny else p0z + s*nz;
end DeltaForwardKinematics;
