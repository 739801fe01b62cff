model ValveCylinder "Valve-controlled symmetric cylinder: sharp-edged orifices, two chamber pressures, piston with load"
  parameter Real Ps(unit="Pa") = 17e6 "supply pressure";
  parameter Real Pt(unit="Pa") = 0 "tank pressure";
  parameter Real m(unit="kg") = 12.3 "moving mass";
  parameter Real d(unit="N.s/m") = 250 "viscous friction";
  parameter Real beta(unit="Pa") = 689e6 "bulk modulus of the oil";
  parameter Real k(unit="N/m") = 30e3 "load stiffness";
  parameter Real A(unit="m2") = 6.33e-4 "piston area, both sides";
  parameter Real V0(unit="m3") = 88.7e-6 "line volume per side";
  parameter Real rho(unit="kg/m3") = 847 "oil density";
  parameter Real Cd = 0.6 "discharge coefficient";
  parameter Real w(unit="m") = 20.75e-3 "orifice area gradient";
  parameter Real L(unit="m") = 0.5 "stroke";
  parameter Real dp_lam(unit="Pa") = 1e5 "laminar transition of the orifice";
  parameter Real xv_max(unit="m") = 1e-3 "rated spool opening";
  input Real spool(unit="m") "spool position command";
  input Real load_force(unit="N") "external load force against the piston";
  output Real position(unit="m") "piston position";
  output Real velocity(unit="m/s") "piston velocity";
  output Real pressure_a(unit="Pa") "chamber A pressure";
  output Real pressure_b(unit="Pa") "chamber B pressure";
  // at rest at 5 cm without load force: A (p1 - p2) = k x, p1 + p2 = Ps
  Real x(start=0.05, fixed=true, unit="m") "piston position state";
  Real v(start=0, fixed=true, unit="m/s") "piston velocity state";
  Real p1(start=(Ps + k*0.05/A)/2, fixed=true, unit="Pa") "chamber A pressure state";
  Real p2(start=(Ps - k*0.05/A)/2, fixed=true, unit="Pa") "chamber B pressure state";
  Real xv(unit="m") "spool position, clipped to the rated opening";
  Real q1(unit="m3/s") "flow into chamber A";
  Real q2(unit="m3/s") "flow out of chamber B";
equation
  xv = min(max(spool, -xv_max), xv_max);
  // the branches test the input, of the same sign as xv: rumoca 0.9.13 evaluates a relation on
  // an algebraic variable at an event from its value before the event (the spool's last sign)
  q1 = if spool >= 0 then Cd*w*xv*sqrt(2/rho)*(Ps - p1)/sqrt(sqrt((Ps - p1)^2 + dp_lam^2))
       else Cd*w*xv*sqrt(2/rho)*(p1 - Pt)/sqrt(sqrt((p1 - Pt)^2 + dp_lam^2));
  q2 = if spool >= 0 then Cd*w*xv*sqrt(2/rho)*(p2 - Pt)/sqrt(sqrt((p2 - Pt)^2 + dp_lam^2))
       else Cd*w*xv*sqrt(2/rho)*(Ps - p2)/sqrt(sqrt((Ps - p2)^2 + dp_lam^2));
  der(x) = v;
  m*der(v) = A*(p1 - p2) - d*v - k*x - load_force;
  der(p1) = beta/(V0 + A*x)*(q1 - A*v);
  der(p2) = beta/(V0 + A*(L - x))*(A*v - q2);
  position = x;
  velocity = v;
  pressure_a = p1;
  pressure_b = p2;
end ValveCylinder;
