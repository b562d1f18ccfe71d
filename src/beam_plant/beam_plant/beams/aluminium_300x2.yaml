# Aluminium 6061 strip, 300 mm x 30 mm x 2 mm (not in the thesis).
# Material: typical handbook values; the Kelvin-Voigt factor gives
# a first-mode damping ratio of the order of the thesis beam's. Patch: the thesis's piezo
# ceramics (Bin Wang, PhD thesis, 2022, Table 1.2), 0.5 mm thick.
format: 1
name: aluminium_300x2
source: handbook values of aluminium 6061; patch of Bin Wang, PhD thesis, 2022, Table 1.2
material:
  youngs_modulus_pa: 69.0e9
  density_kg_m3: 2700.0
  kelvin_voigt_pa_s: 6.0e6
geometry:
  length_m: 0.30
  width_m: 0.030
  thickness_m: 0.0020
patch:
  start_m: 0.010
  end_m: 0.071
  youngs_modulus_pa: 7.06e10
  d31_m_per_v: -1.8e-10
  thickness_m: 0.0005       # r_a = (h + t_p) / 2
gauge:
  position_m: 0.09
fluid:                      # dry unless submerged_length_m says otherwise
  density_kg_m3: 1000.0
  viscosity_pa_s: 1.0e-3
  gap_m: 0.01
  submerged_length_m: 0.0   # added_mass_coefficient: the potential-flow default pi b^2 / (4 A)
