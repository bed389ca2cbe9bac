//! Every WGSL file under `shaders/` parses and validates with naga (the compiler wgpu uses),
//! as the binary compiles it: `common.wgsl` prepended to each stage.

use rotorcast::gpu::shaders::{Stage, COMMON, STAGES};

fn validate(name: &str, source: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    module
}

#[test]
fn common_declarations_validate_alone() {
    validate("common.wgsl", COMMON);
}

#[test]
fn every_stage_validates_with_its_entry_points() {
    for stage in STAGES {
        let Stage {
            file, entry_points, ..
        } = stage;
        let module = validate(file, &stage.full_source());
        let mut found: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        found.sort();
        let mut want = entry_points.to_vec();
        want.sort();
        assert_eq!(found, want, "{file}: entry points");
        for ep in &module.entry_points {
            assert_eq!(ep.stage, naga::ShaderStage::Compute, "{file}: {}", ep.name);
            assert_eq!(
                ep.workgroup_size,
                [256, 1, 1],
                "{file}: {} workgroup size (WG in common.wgsl)",
                ep.name
            );
        }
    }
}

#[test]
fn every_shader_file_is_a_listed_stage() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl") && n != "common.wgsl")
        .collect();
    files.sort();
    let mut listed: Vec<&str> = STAGES.iter().map(|s| s.file).collect();
    listed.sort();
    assert_eq!(
        files, listed,
        "shaders/ and gpu::shaders::STAGES must list the same files"
    );
}
