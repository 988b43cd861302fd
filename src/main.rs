//! The `snowkey` binary: parse arguments, call the library, map errors to exit codes.

use clap::Parser;

mod cli;

fn main() -> std::process::ExitCode {
    // Like other Unix tools, stop quietly when the reader of stdout goes away
    // (`snowkey inspect --json ... | head`) instead of panicking on the failed print.
    #[cfg(unix)]
    // SAFETY: restores the default action of one signal at start-up, before any thread.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    #[cfg(unix)]
    fpe_guard::install();
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    tune_allocator();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            std::process::ExitCode::from(1)
        }
    }
}

/// glibc's malloc serves every block of 128 KiB or more with its own `mmap` and unmaps it
/// on `free` (the threshold adapts upwards only slowly), and gives the top of the heap back
/// at 128 KiB free: a sample's frames, event columns and voxel grids (1-20 MB each, made and
/// dropped per sample) were then faulted in afresh, page by page, every time. Blocks up to
/// 32 MiB now come from the heap, and up to 64 MiB of free heap stays mapped for the next
/// sample: a `generate` of the fixture recipe spends half the system time (0.45 -> 0.23 s)
/// for ~30 % more peak RSS (docs/performance.md, "Allocator"). Process-wide, so the binary
/// sets it, not the library (the Python package leaves the interpreter's malloc alone).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn tune_allocator() {
    // SAFETY: mallopt only changes two malloc parameters; called once at start-up, before
    // any other thread exists. A refused value (returns 0) leaves glibc's default.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 64 << 20);
    }
}

/// The error and its causes joined by ": ", like `{e:#}`, without repeating: a cause whose
/// text the message already holds (library errors print their source) is skipped, and a
/// cause that restates the message so far (a `FILE` context over `FILE: line 3: ...`)
/// replaces it.
fn message(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if msg.contains(&c) {
            continue;
        }
        if c.starts_with(&msg) {
            msg = c;
        } else {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

/// Rust code cannot raise `SIGFPE` (integer division by zero panics), but C libraries can:
/// Debian's libhdf5 1.10, linked by `--no-default-features`, divides by a corrupt file's
/// zero chunk dimension inside `H5Dopen` (docs/fuzzing.md, finding 11). Instead of dying by
/// the signal, the process then prints an error that starts with the files named on its
/// command line and exits with 1, like every other input error.
#[cfg(unix)]
mod fpe_guard {
    use std::sync::OnceLock;

    static MESSAGE: OnceLock<Vec<u8>> = OnceLock::new();

    extern "C" fn on_fpe(_: libc::c_int) {
        // Only async-signal-safe calls: write(2) of a prepared buffer, then _exit.
        if let Some(m) = MESSAGE.get() {
            // SAFETY: the buffer lives for the whole process and is never written again.
            unsafe {
                libc::write(2, m.as_ptr().cast(), m.len());
            }
        }
        // SAFETY: _exit is async-signal-safe and ends the process at once.
        unsafe { libc::_exit(1) }
    }

    pub fn install() {
        let files: Vec<String> = std::env::args_os()
            .skip(1)
            .filter(|a| std::path::Path::new(a).exists())
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let head = if files.is_empty() {
            "an input file".to_string()
        } else {
            files.join(", ")
        };
        let _ = MESSAGE.set(
            format!(
                "error: {head}: the HDF5 library crashed (SIGFPE) reading a corrupt file; \
                 this build links the system libhdf5, which cannot refuse some corrupt files \
                 cleanly (the default build, feature `static`, does)\n"
            )
            .into_bytes(),
        );
        // SAFETY: sets the action of one signal at start-up, before any thread; the handler
        // only calls async-signal-safe functions.
        unsafe {
            libc::signal(
                libc::SIGFPE,
                on_fpe as extern "C" fn(libc::c_int) as libc::sighandler_t,
            );
        }
    }
}
