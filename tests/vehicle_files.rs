//! Bad vehicle files give errors that name the file, the line and column, the key and what
//! was expected; non-physical values say why. Nothing panics.

mod common;
use common::*;
use marine_sitl::config::{build_vehicle, parse_vehicle_str, ConfigError};
use std::path::Path;

fn error_of(text: &str) -> String {
    let path = Path::new("params/vehicles/bad.toml");
    match parse_vehicle_str(text, path).and_then(|f| build_vehicle(&f, path)) {
        Ok(_) => panic!("accepted a bad file"),
        Err(e) => e.to_string(),
    }
}

fn good() -> String {
    submerged_body(0.01, "")
}

#[test]
fn unknown_key_is_named_with_its_line() {
    let text = good().replace("mass_kg = 10.0", "mass_kg = 10.0\nmas_kg = 3.0");
    let e = error_of(&text);
    assert!(e.contains("bad.toml"), "{e}");
    assert!(e.contains("line 13, column 1"), "{e}");
    assert!(e.contains("unknown field `mas_kg`"), "{e}");
    assert!(e.contains("mass_kg"), "lists the expected keys: {e}");
}

#[test]
fn wrong_type_says_what_was_expected() {
    let text = good().replace("mass_kg = 10.0", "mass_kg = \"heavy\"");
    let e = error_of(&text);
    assert!(
        e.contains("bad.toml") && e.contains("line 12, column 11"),
        "{e}"
    );
    assert!(
        e.contains("invalid type: string \"heavy\", expected f64"),
        "{e}"
    );
}

#[test]
fn missing_field_is_named() {
    let text = good().replace("displaced_volume_m3 = 0.01\n", "");
    let e = error_of(&text);
    assert!(e.contains("missing field `displaced_volume_m3`"), "{e}");
    assert!(e.contains("line"), "{e}");
}

#[test]
fn wrong_matrix_shape_is_explained() {
    let text = good().replace(
        "inertia_kg_m2 = [0.2, 0.3, 0.4]",
        "inertia_kg_m2 = [0.2, 0.3]",
    );
    let e = error_of(&text);
    assert!(
        e.contains("expected 3 numbers (the diagonal) or 3 rows of 3 numbers"),
        "{e}"
    );
    assert!(e.contains("line 13, column 17"), "{e}");
}

#[test]
fn syntax_error_names_line_and_column() {
    let text = good().replace("mass_kg = 10.0", "mass_kg = = 10.0");
    let e = error_of(&text);
    assert!(
        e.contains("bad.toml") && e.contains("line 12, column 11"),
        "{e}"
    );
}

#[test]
fn non_physical_values_say_why() {
    let cases = [
        (
            "mass_kg = 10.0",
            "mass_kg = -1.0",
            "body.mass_kg: must be positive, got -1",
        ),
        (
            "mass_kg = 10.0",
            "mass_kg = 0.0",
            "body.mass_kg: must be positive, got 0",
        ),
        (
            "inertia_kg_m2 = [0.2, 0.3, 0.4]",
            "inertia_kg_m2 = [0.2, -0.3, 0.4]",
            "not positive definite",
        ),
        (
            "inertia_kg_m2 = [0.2, 0.3, 0.4]",
            "inertia_kg_m2 = [[0.2, 0.5, 0.0], [0.5, 0.3, 0.0], [0.0, 0.0, 0.4]]",
            "not positive definite",
        ),
        (
            "inertia_kg_m2 = [0.2, 0.3, 0.4]",
            "inertia_kg_m2 = [[0.2, 0.01, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.4]]",
            "must be symmetric",
        ),
        (
            "displaced_volume_m3 = 0.01",
            "displaced_volume_m3 = -0.01",
            "body.displaced_volume_m3: must be zero or positive",
        ),
        (
            "height_m = 0.3",
            "height_m = 0.0",
            "body.height_m: must be positive",
        ),
        (
            "water_density_kg_m3 = 1000.0",
            "water_density_kg_m3 = 0.0",
            "environment.water_density_kg_m3",
        ),
    ];
    for (from, to, want) in cases {
        let e = error_of(&good().replace(from, to));
        assert!(e.contains("bad.toml") && e.contains(want), "{to}: {e}");
    }
}

#[test]
fn a_surface_craft_must_float_where_its_restoring_matrix_says() {
    let text = r#"
[vehicle]
name = "raft"
kind = "surface"
[body]
mass_kg = 100.0
inertia_kg_m2 = [10, 20, 25]
displaced_volume_m3 = 0.05
[hydrostatics]
waterplane_area_m2 = 1.0
gm_transverse_m = 0.5
gm_longitudinal_m = 2.0
"#;
    let e = error_of(text);
    assert!(e.contains("must float at z = 0"), "{e}");
}

#[test]
fn a_missing_file_is_an_error_not_a_panic() {
    let e = marine_sitl::config::load_vehicle(Path::new("no/such/vehicle.toml")).unwrap_err();
    assert!(matches!(e, ConfigError::Io { .. }));
    assert!(e.to_string().contains("no/such/vehicle.toml"));
}

fn with_actuator(actuator: &str) -> String {
    format!("{}\n[[actuators]]\n{actuator}\n", good())
}

#[test]
fn actuator_errors_point_at_their_own_line_and_key() {
    let thruster = "kind = \"propeller\"\nname = \"prop\"\nposition_m = [-0.5, 0, 0]\ndirection = [1, 0, 0]\nshaft_speed_max = 100.0\nk_forward = 0.01";
    // A good one loads.
    let path = Path::new("params/vehicles/bad.toml");
    let text = with_actuator(thruster);
    build_vehicle(&parse_vehicle_str(&text, path).unwrap(), path).unwrap();
    let line_of =
        |text: &str, needle: &str| text.lines().position(|l| l.contains(needle)).unwrap() + 1;

    let bad_type =
        with_actuator(&thruster.replace("shaft_speed_max = 100.0", "shaft_speed_max = \"fast\""));
    let e = error_of(&bad_type);
    assert!(
        e.contains(&format!("line {}", line_of(&bad_type, "\"fast\""))),
        "{e}"
    );
    assert!(
        e.contains("invalid type: string \"fast\", expected f64"),
        "{e}"
    );

    let foreign = with_actuator(&format!("{thruster}\nhinge_axis = [0, 0, 1]"));
    let e = error_of(&foreign);
    // A key of another kind says so, at its own line (and the message lists the keys the
    // kind does take).
    assert!(
        e.contains("actuators[0] (prop), a `propeller` actuator")
            && e.contains(&format!("line {}", line_of(&foreign, "hinge_axis")))
            && e.contains(
                "`hinge_axis` does not apply to a `propeller` actuator (only to a `fin` actuator)"
            )
            && e.contains("it takes `kind`, `name`, `position_m`"),
        "{e}"
    );

    let missing = with_actuator(&thruster.replace("shaft_speed_max = 100.0\n", ""));
    let e = error_of(&missing);
    assert!(
        e.contains("actuators[0] (prop), a `propeller` actuator")
            && e.contains(&format!("line {}", line_of(&missing, "[[actuators]]")))
            && e.contains("missing field `shaft_speed_max`"),
        "{e}"
    );

    // The keys every kind has are checked as strictly as the kind's own.
    let misspelt = with_actuator(&thruster.replace("name =", "nmae ="));
    let e = error_of(&misspelt);
    assert!(
        e.contains(&format!("line {}", line_of(&misspelt, "nmae")))
            && e.contains("unknown field `nmae`, expected one of `kind`, `name`"),
        "{e}"
    );
    let e = error_of(&with_actuator(
        &thruster.replace("kind = \"propeller\"\n", ""),
    ));
    assert!(
        e.contains("actuators[0] (prop)") && e.contains("missing field `kind`"),
        "{e}"
    );
    let e = error_of(&with_actuator(
        &thruster.replace("[-0.5, 0, 0]", "[-0.5, 0]"),
    ));
    assert!(
        e.contains("invalid length 2, expected an array of length 3"),
        "{e}"
    );

    let fin = "kind = \"fin\"\nname = \"rudder\"\nposition_m = [-0.5, 0, 0]\nhinge_axis = [0, 0, -1]\narea_m2 = 0.01\nmax_deflection_deg = 30\nlift = { model = \"linear\", cl_alfa = 3.0 }";
    let bad_lift = with_actuator(fin);
    let e = error_of(&bad_lift);
    assert!(
        e.contains(&format!("line {}", line_of(&bad_lift, "cl_alfa")))
            && e.contains("unknown field `cl_alfa`"),
        "{e}"
    );
    let e = error_of(&with_actuator(
        &fin.replace("cl_alfa = 3.0", "file = \"x.csv\""),
    ));
    assert!(
        e.contains("actuators[0] (rudder), a `fin` actuator")
            && e.contains("`file` does not apply to the `linear` lift model"),
        "{e}"
    );

    // A fin's incidence model: one of two names, and only on a fin.
    let good_fin = fin.replace("cl_alfa = 3.0", "cl_alpha_per_rad = 3.0");
    let bad_incidence = with_actuator(&format!("{good_fin}\nincidence = \"sideways\""));
    let e = error_of(&bad_incidence);
    assert!(
        e.contains(&format!("line {}", line_of(&bad_incidence, "sideways")))
            && e.contains("unknown variant `sideways`, expected `local_flow` or `deflection`"),
        "{e}"
    );
    let prop_incidence = with_actuator(&format!("{thruster}\nincidence = \"deflection\""));
    let e = error_of(&prop_incidence);
    assert!(
        e.contains(&format!("line {}", line_of(&prop_incidence, "incidence")))
            && e.contains("`incidence` does not apply to a `propeller` actuator"),
        "{e}"
    );
}

#[test]
fn an_actuators_kind_may_come_after_its_keys_and_its_lift_be_a_table_of_its_own() {
    // TOML tables have no order: `kind` decides the keys wherever it is written, and a fin's
    // lift may be an inline table or a [actuators.lift] sub-table.
    let fin_first_keys = format!(
        "{}\n[[actuators]]\nname = \"rudder\"\nposition_m = [-0.5, 0, 0]\nhinge_axis = [0, 0, -1]\narea_m2 = 0.01\nmax_deflection_deg = 30\nkind = \"fin\"\n[actuators.lift]\ncl_alpha_per_rad = 3.0\nmodel = \"linear\"\n",
        good()
    );
    let path = Path::new("params/vehicles/reordered.toml");
    let v = build_vehicle(&parse_vehicle_str(&fin_first_keys, path).unwrap(), path).unwrap();
    assert_eq!(v.actuators[0].name, "rudder");
    assert_eq!(v.actuators[0].kind_name(), "fin");
    // A wrong key in the sub-table still says its own line.
    let bad = fin_first_keys.replace("cl_alpha_per_rad = 3.0", "cl_alpha = 3.0");
    let e = error_of(&bad);
    let line = bad.lines().position(|l| l.contains("cl_alpha =")).unwrap() + 1;
    assert!(
        e.contains(&format!("line {line}")) && e.contains("unknown field `cl_alpha`"),
        "{e}"
    );
}
