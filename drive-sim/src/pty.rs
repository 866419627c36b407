//! A pseudo-terminal as a CAN adapter's serial port: the bridge opens the slave path, the
//! emulator reads and writes the master, non-blocking (a full pty buffer drops what does not fit,
//! as a full adapter FIFO would; blocking there deadlocks both ends).

use anyhow::{bail, Context, Result};
use std::ffi::CStr;
use std::path::Path;

pub struct Pty {
    pub master: i32,
    /// Kept open so the master never reads EIO while the host reconnects.
    _slave: i32,
    pub slave_path: String,
}

impl Pty {
    pub fn open() -> Result<Pty> {
        let (mut m, mut s) = (-1, -1);
        // SAFETY: openpty writes two fds; null name/termios/winsize are allowed.
        let r = unsafe { libc::openpty(&mut m, &mut s, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
        if r != 0 {
            bail!("openpty: {}", std::io::Error::last_os_error());
        }
        // SAFETY: valid fds; termios zeroed then filled by tcgetattr.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            libc::tcgetattr(s, &mut t);
            libc::cfmakeraw(&mut t);
            libc::tcsetattr(s, libc::TCSANOW, &t);
            let fl = libc::fcntl(m, libc::F_GETFL);
            libc::fcntl(m, libc::F_SETFL, fl | libc::O_NONBLOCK);
        }
        // SAFETY: ptsname on a valid master; copied out at once.
        let name = unsafe { CStr::from_ptr(libc::ptsname(m)) }.to_string_lossy().to_string();
        Ok(Pty { master: m, _slave: s, slave_path: name })
    }

    /// Links `path` to the slave (replacing an old link).
    pub fn link(&self, path: &str) -> Result<()> {
        let p = Path::new(path);
        if p.symlink_metadata().is_ok() {
            std::fs::remove_file(p).with_context(|| format!("removing the old {path}"))?;
        }
        std::os::unix::fs::symlink(&self.slave_path, p).with_context(|| format!("linking {path} → {}", self.slave_path))
    }

    /// Reads what is there (non-blocking).
    pub fn read(&self, buf: &mut [u8]) -> usize {
        // SAFETY: valid fd and buffer.
        let n = unsafe { libc::read(self.master, buf.as_mut_ptr().cast(), buf.len()) };
        n.max(0) as usize
    }

    /// Writes what fits; returns false if it did not all fit.
    pub fn write(&self, b: &[u8]) -> bool {
        // SAFETY: valid fd and buffer.
        let n = unsafe { libc::write(self.master, b.as_ptr().cast(), b.len()) };
        n == b.len() as isize
    }
}
