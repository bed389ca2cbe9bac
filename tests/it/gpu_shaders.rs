//! The interface between the host and the kernels: every WGSL file under `shaders/` parses and
//! validates with naga (the compiler wgpu uses) as the binary compiles it (generated prelude,
//! `common.wgsl`, the stage), and the compiled modules agree with `gpu::interface`: binding
//! numbers, names, address spaces and element types, each entry point's exact binding list,
//! the struct layouts against the Rust structs' offsets, and the shared constants. No shader
//! file may declare a binding, a shared constant or a shared struct of its own.

use naga::{AddressSpace, StorageAccess, TypeInner};
use rotorcast::gpu::interface::{
    self as iface, Access, Batch, DetectParams, Pass, SortTile, ALL_BINDINGS, CONSTANTS,
    JOB_FIELDS, PIXEL_STATE_FIELDS,
};
use rotorcast::gpu::shaders::{Stage, SHARED, STAGES};

fn validate(name: &str, source: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    (module, info)
}

/// The WGSL spelling of a type the interface names (`u32`, `vec2<u32>`, a struct).
fn type_name(module: &naga::Module, ty: naga::Handle<naga::Type>) -> String {
    let t = &module.types[ty];
    match &t.inner {
        TypeInner::Scalar(s) if s.kind == naga::ScalarKind::Uint && s.width == 4 => "u32".into(),
        TypeInner::Atomic(s) if s.kind == naga::ScalarKind::Uint && s.width == 4 => {
            "atomic<u32>".into()
        }
        TypeInner::Vector { size, scalar }
            if scalar.kind == naga::ScalarKind::Uint && scalar.width == 4 =>
        {
            format!("vec{}<u32>", *size as u8)
        }
        TypeInner::Struct { .. } => t.name.clone().unwrap_or_default(),
        other => format!("{other:?}"),
    }
}

/// How a global of the module is declared, in the interface's terms: (access, element type).
fn declared(module: &naga::Module, g: &naga::GlobalVariable) -> (Access, String) {
    match g.space {
        AddressSpace::Uniform => (Access::Uniform, type_name(module, g.ty)),
        AddressSpace::Storage { access } => {
            let TypeInner::Array { base, .. } = module.types[g.ty].inner else {
                panic!("{:?}: a storage binding that is not an array", g.name);
            };
            let el = type_name(module, base);
            match (
                access.contains(StorageAccess::STORE),
                el.strip_prefix("atomic<").and_then(|s| s.strip_suffix('>')),
            ) {
                (true, Some(inner)) => (Access::Atomic, inner.to_string()),
                (true, None) => (Access::ReadWrite, el),
                (false, _) => (Access::Read, el),
            }
        }
        other => panic!("{:?}: binding in address space {other:?}", g.name),
    }
}

#[test]
fn every_stage_validates_and_matches_the_interface() {
    for stage in STAGES {
        let Stage { file, entry_points, .. } = stage;
        let (module, info) = validate(file, &stage.full_source());
        let mut found: Vec<&str> = module.entry_points.iter().map(|e| e.name.as_str()).collect();
        found.sort();
        let mut want: Vec<&str> = entry_points.iter().map(|e| e.name).collect();
        want.sort();
        assert_eq!(found, want, "{file}: entry points");
        // Each binding as the interface defines it.
        for (_, g) in module.global_variables.iter() {
            let Some(rb) = &g.binding else { continue };
            assert_eq!(rb.group, 0, "{file}: {:?} in group {}", g.name, rb.group);
            let b = ALL_BINDINGS.iter().find(|b| b.number == rb.binding).unwrap_or_else(|| {
                panic!("{file}: binding {} is not in gpu::interface", rb.binding)
            });
            assert_eq!(g.name.as_deref(), Some(b.name), "{file}: binding {}'s name", b.number);
            assert_eq!(declared(&module, g).1, b.element, "{file}: {}'s element type", b.name);
        }
        for (k, ep) in module.entry_points.iter().enumerate() {
            assert_eq!(ep.stage, naga::ShaderStage::Compute, "{file}: {}", ep.name);
            assert_eq!(
                ep.workgroup_size,
                [iface::WG, 1, 1],
                "{file}: {} workgroup size (WG)",
                ep.name
            );
            // The bindings the entry point really uses, with their declared access, are its list.
            let fun = info.get_entry_point(k);
            let mut used: Vec<(u32, Access)> = module
                .global_variables
                .iter()
                .filter(|(h, g)| g.binding.is_some() && !fun[*h].is_empty())
                .map(|(_, g)| (g.binding.as_ref().unwrap().binding, declared(&module, g).0))
                .collect();
            used.sort_by_key(|u| u.0);
            let entry = stage.entry(&ep.name).unwrap();
            let mut listed: Vec<(u32, Access)> =
                entry.uses.iter().map(|(b, a)| (b.number, *a)).collect();
            listed.sort_by_key(|u| u.0);
            assert_eq!(
                used, listed,
                "{file}: {}: bindings used by the kernel vs its list in gpu::shaders",
                ep.name
            );
        }
        // The shared structs, field for field, at the Rust offsets.
        for (name, fields, size) in [
            ("Batch", Batch::FIELDS.to_vec(), size_of::<Batch>()),
            ("Pass", Pass::FIELDS.to_vec(), size_of::<Pass>()),
            ("Job", JOB_FIELDS.to_vec(), size_of::<rotorcast::rpm::JobDesc>()),
            ("SortTile", SortTile::FIELDS.to_vec(), size_of::<SortTile>()),
            ("DetectParams", DetectParams::FIELDS.to_vec(), size_of::<DetectParams>()),
            (
                "PixelState",
                PIXEL_STATE_FIELDS.to_vec(),
                size_of::<rotorcast::detect::freq_map::PixelState>(),
            ),
        ] {
            let (_, t) = module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("{file}: no struct {name}"));
            let TypeInner::Struct { members, span } = &t.inner else {
                panic!("{file}: {name} is not a struct")
            };
            let got: Vec<(String, usize)> = members
                .iter()
                .map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize))
                .collect();
            let want: Vec<(String, usize)> =
                fields.iter().map(|(n, o)| (n.to_string(), *o)).collect();
            assert_eq!(got, want, "{file}: struct {name} fields and offsets");
            assert_eq!(*span as usize, size, "{file}: struct {name} size");
        }
        // The shared constants, with the Rust values.
        for (name, value) in CONSTANTS {
            let (_, c) = module
                .constants
                .iter()
                .find(|(_, c)| c.name.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("{file}: no constant {name}"));
            assert_eq!(
                module.global_expressions[c.init],
                naga::Expression::Literal(naga::Literal::U32(value)),
                "{file}: {name}"
            );
        }
    }
}

/// What only the generated prelude may declare: bindings, the shared constants and structs.
fn own_declarations(source: &str) -> Vec<String> {
    let mut bad = Vec::new();
    for line in source.lines().map(str::trim_start).filter(|l| !l.starts_with("//")) {
        if line.contains("@binding") || line.contains("@group") {
            bad.push(line.to_string());
        }
        for (name, _) in CONSTANTS {
            if line.starts_with(&format!("const {name}:"))
                || line.starts_with(&format!("const {name} "))
                || line.starts_with(&format!("override {name}"))
            {
                bad.push(line.to_string());
            }
        }
        for name in ["Batch", "Pass", "Job", "SortTile", "DetectParams", "PixelState"] {
            if line.starts_with(&format!("struct {name} "))
                || line.starts_with(&format!("struct {name}{{"))
            {
                bad.push(line.to_string());
            }
        }
    }
    bad
}

#[test]
fn no_shader_file_declares_what_the_interface_defines() {
    for (file, source) in STAGES.iter().map(|s| (s.file, s.source)).chain(SHARED) {
        assert_eq!(
            own_declarations(source),
            Vec::<String>::new(),
            "{file}: declared outside gpu::interface"
        );
    }
    // The check itself catches each kind.
    for line in [
        "@group(0) @binding(3) var<storage, read> freq: array<u32>;",
        "const WG: u32 = 128u;",
        "struct Job {",
    ] {
        assert_eq!(own_declarations(line).len(), 1, "{line}");
    }
}

#[test]
fn every_shader_file_is_a_listed_stage() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    files.sort();
    let mut listed: Vec<&str> =
        STAGES.iter().map(|s| s.file).chain(SHARED.iter().map(|s| s.0)).collect();
    listed.sort();
    assert_eq!(
        files, listed,
        "shaders/ and gpu::shaders must list the same files (STAGES and SHARED)"
    );
}
