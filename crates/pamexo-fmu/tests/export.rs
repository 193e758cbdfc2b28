//! The FMU from Rust: the archive's layout, and the C interface stepping the scenario to the
//! same result as `pamexo_sim::simulate` (FMPy's checks are in `test_fmpy.py`).

use pamexo_fmu::ffi;
use pamexo_fmu::vars::{Kind, OUTPUT_VR};
use std::ffi::{c_void, CString};

fn tight() -> String {
    let text = pamexo_scenario::presets::text("wrist-paper").unwrap();
    let mut t = text;
    for (k, v) in [
        ("solver.rtol", "1e-12"),
        ("solver.atol_angle_rad", "1e-12"),
        ("solver.atol_rate_rad_per_s", "1e-10"),
        ("solver.atol_pressure_pa", "1e-6"),
        ("schedule.hold_time_s", "2.0"),
    ] {
        t = pamexo_scenario::set_raw(&t, k, v, None).unwrap();
    }
    t
}

#[test]
fn the_archive_holds_the_description_the_binary_and_the_scenario() {
    let text = tight();
    let scenario = pamexo_scenario::parse(&text, "t").unwrap();
    let mut buf = std::io::Cursor::new(Vec::new());
    pamexo_fmu::write_fmu(&scenario, &text, b"\x7fELF-not-really", &mut buf).unwrap();
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(buf.into_inner())).unwrap();
    let names: Vec<String> = zip.file_names().map(String::from).collect();
    assert!(
        names.contains(&"modelDescription.xml".to_string()),
        "{names:?}"
    );
    assert!(
        names.contains(&"binaries/linux64/pamexo_fmu.so".to_string()),
        "{names:?}"
    );
    let mut s = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("resources/scenario.toml").unwrap(), &mut s)
        .unwrap();
    assert_eq!(s, text);
    let xml = pamexo_fmu::model_description(&scenario, &text).unwrap();
    assert!(xml.contains(&pamexo_fmu::guid(&text)));
    assert!(xml.contains("name=\"valve_fe_ext\""));
    assert!(xml.contains("name=\"joints.fe.inertia_kg_m2\""));
    // every parameter carries its unit and the scenario's own range; counts are Integer
    let var = |name: &str| {
        let at = xml
            .find(&format!("name=\"{name}\""))
            .unwrap_or_else(|| panic!("{name}"));
        xml[at..at + xml[at..].find("</ScalarVariable>").unwrap()].to_string()
    };
    let inertia = var("joints.fe.inertia_kg_m2");
    assert!(
        inertia.contains("unit=\"kg.m2\" min=\"1e-7\" max=\"1e1\""),
        "{inertia}"
    );
    let supply = var("environment.supply_bar_abs");
    assert!(supply.contains("unit=\"bar\""), "{supply}");
    assert!(
        xml.contains("<Unit name=\"bar\"><BaseUnit kg=\"1\" m=\"-1\" s=\"-2\" factor=\"1e5\"/>")
    );
    let count = var("plant.muscles_per_side");
    assert!(
        count.contains("<Integer min=\"1\" max=\"16\" start=\"1\""),
        "{count}"
    );
    let slope = var("passive.extension.slope_n_m_per_rad");
    assert!(
        slope.contains("unit=\"N.m/rad\" min=\"0e0\" max=\"1e2\""),
        "{slope}"
    );
    // every unit a variable names is defined
    for part in xml.split(" unit=\"").skip(1) {
        let unit = &part[..part.find('"').unwrap()];
        assert!(xml.contains(&format!("<Unit name=\"{unit}\">")), "{unit}");
    }
}

#[test]
fn the_c_interface_steps_to_the_result_of_simulate() {
    let text = tight();
    let scenario = pamexo_scenario::parse(&text, "t").unwrap();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("scenario.toml"), &text).unwrap();
    let name = CString::new("wrist").unwrap();
    let guid = CString::new(pamexo_fmu::guid(&text)).unwrap();
    let uri = CString::new(format!("file://{}", dir.path().display())).unwrap();
    // SAFETY: the FMI calling sequence, with valid pointers throughout.
    unsafe {
        let c = ffi::fmi2Instantiate(
            name.as_ptr(),
            1,
            guid.as_ptr(),
            uri.as_ptr(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(!c.is_null());
        assert_eq!(ffi::fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(ffi::fmi2EnterInitializationMode(c), 0);
        assert_eq!(ffi::fmi2ExitInitializationMode(c), 0);
        let reference = pamexo_sim::simulate(&scenario.simulation, &scenario.solver).unwrap();
        let m = &scenario.simulation.model;
        let vars = pamexo_fmu::vars::variables(&scenario).unwrap();
        let inputs: Vec<u32> = vars
            .iter()
            .filter(|v| matches!(v.kind, Kind::Input(_)))
            .map(|v| v.vr)
            .collect();
        let h = scenario.simulation.output_interval;
        let theta_fe = OUTPUT_VR; // the first output
        let mut worst: f64 = 0.0;
        for k in 0..reference.len() - 1 {
            let t = k as f64 * h;
            let states = scenario.simulation.schedule.states_at(t + 1e-9);
            let codes: Vec<i32> = states[..m.muscle_count()]
                .iter()
                .map(|s| i32::from(s.code()))
                .collect();
            assert_eq!(
                ffi::fmi2SetInteger(c, inputs.as_ptr(), inputs.len(), codes.as_ptr()),
                0
            );
            assert_eq!(ffi::fmi2DoStep(c, t, h, 1), 0);
            let mut v = 0.0;
            assert_eq!(ffi::fmi2GetReal(c, &theta_fe, 1, &mut v), 0);
            let want = reference.state(k + 1)[m.angle_index(0)];
            worst = worst.max((v - want).abs());
        }
        let range = reference
            .slot(m.angle_index(0))
            .iter()
            .fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(
            worst <= 1e-6 * range,
            "theta_fe differs by {worst:e} rad over a range of {range:e}"
        );
        // a step from the wrong time is refused, not run
        assert_eq!(ffi::fmi2DoStep(c, 0.0, h, 1), 3);
        let mut state: *mut c_void = std::ptr::null_mut();
        assert_eq!(ffi::fmi2GetFMUstate(c, &mut state), 0);
        assert_eq!(ffi::fmi2FreeFMUstate(c, &mut state), 0);
        ffi::fmi2FreeInstance(c);
    }
}
