//! FMI 3.0 and FMI 2.0 co-simulation FMUs of pwlctl controllers (`docs/fmu.md`).
//!
//! * [`model`]: the variable table and the model an FMU instance runs (safe Rust, shared with the
//!   C API of `pwlctl-fmu`, the binary inside the `.fmu`);
//! * [`xml`]: `modelDescription.xml` for both FMI versions from that table;
//! * [`export`]: writes a ready `.fmu` for a scenario file.

pub mod model;
pub mod xml;

use std::io::Write as _;
use std::path::{Path, PathBuf};

use pwlctl_core::block::Method;
use pwlctl_sim::scenario::{ControllerKind, Scenario, ScenarioError, SolverSettings};

use model::{CONFIG_FILE, FmuConfig, MODEL_IDENTIFIER, SCENARIO_FILE};

/// The FMI version of the exported unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FmiVersion {
    /// FMI 2.0 co-simulation.
    V2,
    /// FMI 3.0 co-simulation.
    #[default]
    V3,
}

/// What to export.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ExportOptions {
    /// The controller (default: the scenario's `controller.kind`).
    pub controller: Option<ControllerKind>,
    /// FMI 3.0 or 2.0.
    pub fmi: FmiVersion,
    /// The built `pwlctl-fmu` library to package (default: found with [`find_library`]).
    pub library: Option<PathBuf>,
}

/// What [`export`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportReport {
    /// The `.fmu` written.
    pub out: PathBuf,
    /// The library packaged.
    pub library: PathBuf,
    /// The controller exported.
    pub controller: ControllerKind,
    /// The controller's period, the FMU's fixed internal step (s).
    pub dt: f64,
    /// Number of inputs (`r` and the states).
    pub inputs: usize,
    /// Number of outputs.
    pub outputs: usize,
    /// Number of parameters.
    pub parameters: usize,
    /// The instantiation token / GUID.
    pub token: String,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The scenario or the controller does not build.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The FMU binary is not built.
    #[error(
        "the FMU binary {name} was not found in {searched}; build it with `cargo build{profile} -p pwlctl-fmu` (or pass its path)"
    )]
    LibraryMissing {
        /// The file looked for.
        name: String,
        /// Where.
        searched: String,
        /// ` --release` when the running program is a release build.
        profile: &'static str,
    },
    /// This platform has no FMI platform name here.
    #[error("no FMI binary folder is known for this platform ({0})")]
    Platform(String),
    /// Reading or writing a file failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        error: std::io::Error,
    },
    /// Writing the zip archive failed.
    #[error("{path}: {reason}")]
    Zip {
        /// The `.fmu`.
        path: PathBuf,
        /// The error.
        reason: String,
    },
    /// The exported resources do not load back (a bug: reported rather than packaged).
    #[error("the FMU's resources do not load back: {0}")]
    Check(String),
}

/// File name of the built `pwlctl-fmu` library on this platform.
pub fn library_file_name() -> &'static str {
    if cfg!(target_os = "windows") {
        "pwlctl_fmu.dll"
    } else if cfg!(target_os = "macos") {
        "libpwlctl_fmu.dylib"
    } else {
        "libpwlctl_fmu.so"
    }
}

/// The binary's folder and file name inside the `.fmu` for `fmi` on this platform.
///
/// # Errors
/// [`ExportError::Platform`] for a platform FMI names no folder for here.
pub fn binary_path(fmi: FmiVersion) -> Result<String, ExportError> {
    let (arch, os) = (std::env::consts::ARCH, std::env::consts::OS);
    let (dir, ext) = match (fmi, arch, os) {
        (FmiVersion::V3, "x86_64" | "aarch64", "linux") => (format!("{arch}-linux"), "so"),
        (FmiVersion::V3, "x86_64" | "aarch64", "macos") => (format!("{arch}-darwin"), "dylib"),
        (FmiVersion::V3, "x86_64" | "aarch64", "windows") => (format!("{arch}-windows"), "dll"),
        (FmiVersion::V2, "x86_64", "linux") => ("linux64".into(), "so"),
        (FmiVersion::V2, "x86_64" | "aarch64", "macos") => ("darwin64".into(), "dylib"),
        (FmiVersion::V2, "x86_64", "windows") => ("win64".into(), "dll"),
        _ => return Err(ExportError::Platform(format!("{arch}-{os}"))),
    };
    Ok(format!("binaries/{dir}/{MODEL_IDENTIFIER}.{ext}"))
}

/// The built library next to the running program (`target/<profile>/`, or its parent when the
/// program is a test or an example in `target/<profile>/deps/` or `examples/`).
///
/// # Errors
/// [`ExportError::LibraryMissing`] with the `cargo build` command that builds it.
pub fn find_library() -> Result<PathBuf, ExportError> {
    let exe = std::env::current_exe().map_err(|e| ExportError::Io {
        path: PathBuf::from("<current executable>"),
        error: e,
    })?;
    let mut dirs = Vec::new();
    if let Some(d) = exe.parent() {
        dirs.push(d.to_path_buf());
        if d.file_name()
            .is_some_and(|n| n == "deps" || n == "examples")
            && let Some(p) = d.parent()
        {
            dirs.push(p.to_path_buf());
        }
    }
    find_library_in(&dirs)
}

/// The built library in the first of `dirs` that has it.
///
/// # Errors
/// [`ExportError::LibraryMissing`] naming the folders and the `cargo build` command (with
/// `--release` when a folder is a release profile's).
pub fn find_library_in(dirs: &[PathBuf]) -> Result<PathBuf, ExportError> {
    let name = library_file_name();
    for d in dirs {
        let p = d.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    let release = dirs
        .iter()
        .any(|d| d.file_name().is_some_and(|n| n == "release"));
    Err(ExportError::LibraryMissing {
        name: name.into(),
        searched: dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(" and "),
        profile: if release { " --release" } else { "" },
    })
}

/// The sampled-data method an FMU of this scenario uses: the scenario's when its solver is
/// `sampled`, else the core's default (RK4).
pub fn method_of(sc: &Scenario) -> Method {
    match sc.simulation.solver {
        SolverSettings::Sampled { method, .. } => method,
        _ => Method::default(),
    }
}

/// The resolved scenario, the controller kind, and the texts of the FMU's two resource files
/// (`scenario.toml`, `pwlctl.toml`).
///
/// # Errors
/// A [`ScenarioError`] when the file does not load or lacks the controller's sections.
pub fn resources(
    scenario: &Path,
    controller: Option<ControllerKind>,
) -> Result<(Scenario, ControllerKind, String, String), ExportError> {
    let sc = Scenario::load(scenario)?;
    let kind = controller.unwrap_or(sc.controller.kind);
    pwlctl_sim::build::validate(&sc, kind)?;
    let text = std::fs::read_to_string(scenario).map_err(|e| ExportError::Io {
        path: scenario.to_path_buf(),
        error: e,
    })?;
    let fmu_text = model::fmu_scenario_text(&text, kind).map_err(|reason| ScenarioError {
        file: scenario.display().to_string(),
        key: "-".into(),
        reason,
    })?;
    let cfg = FmuConfig {
        controller: kind.as_str().into(),
        method: model::method_name(method_of(&sc)).into(),
        pwlctl_version: env!("CARGO_PKG_VERSION").into(),
    };
    let cfg_text = toml::to_string(&cfg).map_err(|e| ExportError::Check(e.to_string()))?;
    Ok((sc, kind, fmu_text, cfg_text))
}

/// Writes the co-simulation FMU of controller `opts.controller` of the scenario file to `out`.
///
/// The `.fmu` holds `modelDescription.xml`, the library for this platform, and `resources/`
/// (`scenario.toml`: the file with the reference replaced by the input `r`; `pwlctl.toml`: the
/// controller and method). The resources are loaded back and the controller built before
/// anything is written.
///
/// # Errors
/// [`ExportError`]: the scenario's problem with its key, the missing library with the command
/// that builds it, I/O.
pub fn export(
    scenario: &Path,
    opts: &ExportOptions,
    out: &Path,
) -> Result<ExportReport, ExportError> {
    let (sc, kind, sc_text, cfg_text) = resources(scenario, opts.controller)?;
    let token = model::token(&sc_text, &cfg_text);
    let cfg: FmuConfig =
        toml::from_str(&cfg_text).map_err(|e| ExportError::Check(e.message().to_string()))?;
    let m = model::Model::new(&sc_text, &cfg).map_err(ExportError::Check)?;
    let vars = m.variables();
    let library = match &opts.library {
        Some(p) => p.clone(),
        None => find_library()?,
    };
    let bin = std::fs::read(&library).map_err(|e| ExportError::Io {
        path: library.clone(),
        error: e,
    })?;
    let desc = format!(
        "pwlctl {} controller of scenario {}{}: inputs r and x1..x{}, sampled every {} s",
        kind.as_str(),
        sc.name,
        sc.description
            .as_deref()
            .map(|d| format!(" ({d})"))
            .unwrap_or_default(),
        sc.n,
        sc.simulation.dt
    );
    let model_name = format!("pwlctl {} {}", sc.name, kind.as_str());
    let header = xml::Header {
        model_name: &model_name,
        description: &desc,
        token: &token,
        dt: sc.simulation.dt,
        stop_time: sc.simulation.t_end(),
    };
    let xml_text = match opts.fmi {
        FmiVersion::V3 => xml::fmi3(&header, vars),
        FmiVersion::V2 => xml::fmi2(&header, vars),
    };
    let entries: Vec<(String, &[u8])> = vec![
        ("modelDescription.xml".into(), xml_text.as_bytes()),
        (binary_path(opts.fmi)?, &bin),
        (format!("resources/{SCENARIO_FILE}"), sc_text.as_bytes()),
        (format!("resources/{CONFIG_FILE}"), cfg_text.as_bytes()),
    ];
    write_zip(out, &entries)?;
    let count = |c: model::Causality| vars.iter().filter(|v| v.causality == c).count();
    Ok(ExportReport {
        out: out.to_path_buf(),
        library,
        controller: kind,
        dt: sc.simulation.dt,
        inputs: count(model::Causality::Input),
        outputs: count(model::Causality::Output),
        parameters: count(model::Causality::Parameter),
        token,
    })
}

fn write_zip(out: &Path, entries: &[(String, &[u8])]) -> Result<(), ExportError> {
    let zerr = |e: &dyn std::fmt::Display| ExportError::Zip {
        path: out.to_path_buf(),
        reason: e.to_string(),
    };
    if let Some(d) = out.parent()
        && !d.as_os_str().is_empty()
    {
        std::fs::create_dir_all(d).map_err(|e| ExportError::Io {
            path: d.to_path_buf(),
            error: e,
        })?;
    }
    // Written under a temporary name beside `out`, flushed, and renamed into place when
    // complete: an interrupted export never leaves a truncated .fmu under the final name.
    let name = out
        .file_name()
        .map_or_else(|| "out.fmu".into(), |n| n.to_string_lossy().into_owned());
    let tmp = out.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    let io = |e: std::io::Error| ExportError::Io {
        path: out.to_path_buf(),
        error: e,
    };
    let written = (|| {
        let file = std::fs::File::create(&tmp).map_err(io)?;
        let mut z = zip::ZipWriter::new(file);
        // Stored (no compression): no compression crates, and importers read it directly.
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .unix_permissions(0o644);
        for (name, data) in entries {
            z.start_file(name.as_str(), opts).map_err(|e| zerr(&e))?;
            z.write_all(data).map_err(|e| zerr(&e))?;
        }
        let file = z.finish().map_err(|e| zerr(&e))?;
        file.sync_all().map_err(io)?;
        std::fs::rename(&tmp, out).map_err(io)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}
