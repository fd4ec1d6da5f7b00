//! `docs/reference.md` is what the variable table generates today.

use std::path::Path;

use fmu_build::reference::{markdown, REFERENCE_COMMAND, REFERENCE_PATH};

#[test]
fn committed_reference_is_current() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(REFERENCE_PATH);
    let committed = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}; write it with `{REFERENCE_COMMAND}`", path.display()));
    let generated = markdown();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| committed.lines().count().min(generated.lines().count()));
        panic!(
            "{REFERENCE_PATH} is not what the variable table generates (first difference at line {}:\n  \
             committed: {:?}\n  generated: {:?}); regenerate it with `{REFERENCE_COMMAND}` (from the \
             workspace root) and commit it",
            line + 1,
            committed.lines().nth(line).unwrap_or("<end>"),
            generated.lines().nth(line).unwrap_or("<end>")
        );
    }
}
