// Expected Tables 3-5 of the two presets, from docs/specs/presets.md ("Expected numbers"), copied from the project's
// planning notes: an independent reproduction made while planning the project. Included by
// the simulator's and the CLI's tests.

/// (preset, table, controller, window, x1, x2) from docs/specs/presets.md.
const EXPECTED: &[(&str, &str, &str, &str, f64, f64)] = &[
    ("eq43", "3", "pid", "", 0.0606278, 0.381324),
    ("eq43", "3", "mrac", "", 0.0501571, 0.0742504),
    ("eq43", "3", "switch", "", 0.0352267, 0.0324675),
    ("eq43", "4", "pid", "r+1", 0.00788, 0.0257689),
    ("eq43", "4", "pid", "r-1", 0.0164837, 0.349694),
    ("eq43", "4", "mrac", "r+1", 0.0153544, 0.0502612),
    ("eq43", "4", "mrac", "r-1", 0.110948, 0.732593),
    ("eq43", "4", "switch", "r+1", 0.0153544, 0.0502612),
    ("eq43", "4", "switch", "r-1", 0.0139481, 0.146144),
    ("eq43", "5", "mrac", "", 0.0500432, 0.365375),
    ("eq43", "5", "switch", "", 4.67094, 1.50917),
    ("eq45", "3", "pid", "", 3.57303e-05, 0.000206722),
    ("eq45", "3", "mrac", "", 0.000840584, 0.00808992),
    ("eq45", "3", "switch", "", 3.57303e-05, 0.000206722),
    ("eq45", "4", "pid", "r+1", 2.93116e-05, 0.00187978),
    ("eq45", "4", "pid", "r-1", 0.000304987, 0.00595241),
    ("eq45", "4", "mrac", "r+1", 0.00113143, 0.0265357),
    ("eq45", "4", "mrac", "r-1", 0.00802908, 0.157575),
    // docs/specs/presets.md: "the switch test never fires, so Switch equals PID" for eq45.
    ("eq45", "4", "switch", "r+1", 2.93116e-05, 0.00187978),
    ("eq45", "4", "switch", "r-1", 0.000304987, 0.00595241),
    ("eq45", "5", "mrac", "", 1.93692e-05, 0.044151),
    ("eq45", "5", "switch", "", 0.0026879, 0.0284165),
];

/// docs/specs/presets.md prints six significant digits, so 1e-5 relative is the most they can support.
const REL: f64 = 1e-5;
