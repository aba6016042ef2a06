//! `navfuse measurements` lists every registered plug-in (the inventory, not a hand list) with
//! its example `measurements:` entry, and every example it prints loads as a plug-in.

use std::process::Command;

#[test]
fn measurements_command_lists_the_inventory_with_examples() {
    let out = Command::new(env!("CARGO_BIN_EXE_navfuse")).arg("measurements").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let registered = navfuse::registered_measurements();
    assert!(registered.len() >= 8, "{registered:?}");
    assert_eq!(text.lines().count(), registered.len(), "{text}");
    for (line, r) in text.lines().zip(&registered) {
        assert!(line.starts_with(r.name) && line.ends_with(r.example_yaml), "{line:?} for {r:?}");
        let example = line.split("example: ").nth(1).unwrap();
        navfuse::testing::plugin_from_yaml(example).unwrap_or_else(|e| panic!("{e}"));
    }
}
