# A shop-size carbon-fibre/epoxy milling extension (tool holder bar) with a steel
# head, cutting aluminium on a 24 000 rpm spindle.  Not from the seed paper.
#
# Sources and choices (SI units below):
# - Geometry: solid CFRP bar, 32 mm diameter, overhang 192 mm (L/D = 6), no taper;
#   typical of composite extensions and boring bars sold for L/D 6-10 (catalogue
#   ranges of anti-vibration bars; D.G. Lee et al., "Manufacturing of a graphite
#   epoxy composite spindle / boring bar", Compos. Struct. 1990s, L/D 5-10).
# - Ply: T700S/epoxy unidirectional, 60 % fibre volume: E11 = 135 GPa,
#   density 1600 kg/m^3 (Toray T700S data sheet, composite properties with
#   #2500 resin); E22 = 8.8 GPa, G12 = 4.5 GPa, nu12 = 0.3 (typical CFRP
#   handbook values, e.g. Daniel & Ishai, Engineering Mechanics of Composite
#   Materials, table of UD carbon/epoxy).  Layup all 0 deg for bending stiffness.
# - Ply damping (specific damping capacities): the seed paper's Table 2 values
#   for graphite/epoxy (from Ni & Adams 1984), kept as the default material's.
# - Head: steel (7850 kg/m^3) cylinder 32 mm diameter x 40 mm long at the free
#   end, as a lumped mass and inertia at x = l: m = 0.253 kg; diametral inertia
#   about the bar end m (3 r^2 + h^2) / 12 + m (h/2)^2 = 1.51e-4 kg m^2 (parallel
#   axis to x = l); polar inertia m r^2 / 2 = 3.2e-5 kg m^2.
# - Damping: total ratio of mode 1 2 % (tap tests of clamped composite bars with a
#   head and a tool-holder joint typically give 1-3 %).
# - Cutting: 2-flute end mill in aluminium 7075, half immersion (up-milling,
#   entry 0 deg, exit 90 deg); Kt = 796 MPa, Kr = 0.212 (Altintas, Manufacturing
#   Automation, 2nd ed., ch. 3, Al 7075-T6 cutting constants).
# - Spindle: 0-24 000 rpm (a common HSK-63 high-speed milling spindle).
# - Map method: zero-order (zoa).  A 2-flute cutter at half immersion has a strongly
#   interrupted cut (harmonic content 0.8), for which `method: auto` picks the
#   semi-discretisation; measured here on a 150-speed grid it gives the same map
#   structure (critical depth 0.359 vs 0.370 mm, pocket peaks 3.17 mm at 7256 rpm
#   and 7.06 mm at 14273 rpm vs 3.34 mm at 7258 rpm and 6.57 mm at 14514 rpm) at
#   about 100 times the cost, so the preset uses zoa: a 2000-speed map in seconds.
#   Set `map.method: sd` for the flip lobes.
# The map (speeds from 1 % of the spindle's maximum, 240 rpm, up to 24 000 rpm) has
# stable pockets several mm deep between the lobes; `chatter-monitor plot` shows them.
name: cfrp-milling-bar-32mm-LD6
material: {density: 1600, E11: 135e9, E22: 8.8e9, G12: 4.5e9, nu12: 0.3}
bar:
  length: 0.192
  tip_outer_radius: 0.016
  taper_ratio: 1.0
  layup: "[0]_8"
  tip_mass: {mass: 0.253, diametral_inertia: 1.51e-4, polar_inertia: 3.2e-5}
damping: {total_ratio: 0.02, internal: true, external: true}
galerkin: {rotary_inertia: energy}
modes: 6
cutting: {teeth: 2, Kt: 796e6, Kr: 0.212, entry_angle_deg: 0, exit_angle_deg: 90}
spindle: {min_rpm: 0, max_rpm: 24000}
map: {speed_points: 2000, depth_max_m: 0.01, method: zoa}
