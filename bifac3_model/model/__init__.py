"""The actuator's static model: geometry and the membrane angle (eqs. 6-8), chamber volumes, the
simplified, ideal and identified force models (eqs. 12, 16, 21) with their characteristics and
stiffness, the validity of an operating point, and the named physical effects the identified model
leaves out."""
