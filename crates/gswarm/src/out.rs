//! Standard output for every command, and what a closed one means.
//!
//! `println!` panics when the reader has gone (`gswarm explain … | head`), with a backtrace
//! for the user. Every command writes through [`out!`]/[`outln!`] instead, which return the
//! write's error; [`main`](crate) ends quietly with status 0 when that error is a broken pipe,
//! as ripgrep does: the reader asked for no more, and nothing failed. Other write errors (a
//! full disk behind a redirect) are real errors and are reported.

use std::io::Write;

/// Writes formatted text to standard output; the error is the write's.
pub fn write(args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    let mut o = std::io::stdout().lock();
    o.write_fmt(args)?;
    // Line-buffered already; an explicit flush makes a closed pipe show on this call, not on
    // a later one or at exit (where it would be lost or panic).
    o.flush()
}

/// Whether an error, anywhere in its chain, is a write to a reader that has gone.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// `print!` that returns the write's error instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {
        $crate::out::write(format_args!($($t)*))
    };
}

/// `println!` that returns the write's error instead of panicking.
macro_rules! outln {
    () => {
        $crate::out::write(format_args!("\n"))
    };
    ($($t:tt)*) => {
        $crate::out::write(format_args!("{}\n", format_args!($($t)*)))
    };
}
