//! The emulator's end of the serial line: a fresh pseudo-terminal (whose slave side the host
//! opens, optionally through a symlink at a fixed path that is re-pointed on every replug), or an
//! existing serial device. All I/O is non-blocking on one descriptor.

use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::path::{Path, PathBuf};

use serialport::{SerialPort, TTYPort};

/// Which line to use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EndpointSpec {
    /// A new pty per plug-in; `link`, if given, is a symlink kept pointing at the current slave.
    Pty {
        /// Stable path for the host (e.g. `/tmp/joystick0`).
        link: Option<PathBuf>,
    },
    /// An existing serial device (e.g. a USB-serial adapter wired to the host's port).
    Device {
        /// Device path.
        path: PathBuf,
        /// Baud rate.
        baud: u32,
    },
}

/// Errors opening or using the line.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    /// Creating the pty failed.
    #[error("cannot create a pseudo-terminal: {0}")]
    Pty(serialport::Error),
    /// Opening the serial device failed.
    #[error("cannot open serial device {path}: {source}")]
    Device {
        /// Path.
        path: String,
        /// Cause.
        source: serialport::Error,
    },
    /// The pty has no slave name.
    #[error("the pseudo-terminal has no slave device name")]
    NoSlaveName,
    /// Creating or re-pointing the symlink failed.
    #[error("cannot point symlink {link} at {target}: {source}")]
    Symlink {
        /// Link path.
        link: String,
        /// Target.
        target: String,
        /// Cause.
        source: io::Error,
    },
    /// fcntl failed.
    #[error("cannot make the line non-blocking: {0}")]
    NonBlocking(io::Error),
}

/// An open line.
pub struct Endpoint {
    /// The descriptor the emulator reads and writes.
    io: TTYPort,
    /// The pty slave, held open so the host may close and reopen without hang-ups.
    _slave: Option<TTYPort>,
    host_path: PathBuf,
    link: Option<PathBuf>,
}

fn set_nonblocking(fd: RawFd) -> Result<(), EndpointError> {
    // SAFETY: fcntl on a descriptor owned by a live TTYPort.
    let rc = unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags < 0 {
            -1
        } else {
            libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK)
        }
    };
    if rc < 0 {
        return Err(EndpointError::NonBlocking(io::Error::last_os_error()));
    }
    Ok(())
}

/// Points `link` at `target` atomically (a temporary symlink renamed over it).
fn point_symlink(link: &Path, target: &Path) -> Result<(), EndpointError> {
    let err = |source| EndpointError::Symlink {
        link: link.display().to_string(),
        target: target.display().to_string(),
        source,
    };
    let mut tmp = link.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).map_err(err)?;
    std::fs::rename(&tmp, link).map_err(err)
}

impl Endpoint {
    /// Opens the line described by `spec`.
    pub fn open(spec: &EndpointSpec) -> Result<Self, EndpointError> {
        match spec {
            EndpointSpec::Pty { link } => {
                let (master, slave) = TTYPort::pair().map_err(EndpointError::Pty)?;
                let slave_path = PathBuf::from(slave.name().ok_or(EndpointError::NoSlaveName)?);
                set_nonblocking(master.as_raw_fd())?;
                if let Some(link) = link {
                    point_symlink(link, &slave_path)?;
                }
                Ok(Self {
                    io: master,
                    _slave: Some(slave),
                    host_path: link.clone().unwrap_or(slave_path),
                    link: link.clone(),
                })
            }
            EndpointSpec::Device { path, baud } => {
                let port = serialport::new(path.to_string_lossy(), *baud)
                    .open_native()
                    .map_err(|source| EndpointError::Device {
                        path: path.display().to_string(),
                        source,
                    })?;
                set_nonblocking(port.as_raw_fd())?;
                Ok(Self {
                    io: port,
                    _slave: None,
                    host_path: path.clone(),
                    link: None,
                })
            }
        }
    }

    /// The path the host should open.
    pub fn host_path(&self) -> &Path {
        &self.host_path
    }

    /// The descriptor (for poll).
    pub fn fd(&self) -> RawFd {
        self.io.as_raw_fd()
    }

    /// Reads what is available into `buf`; `Ok(0)` if nothing is.
    pub fn read_available(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // SAFETY: `buf` is a valid writable buffer of `buf.len()` bytes.
        let n = unsafe { libc::read(self.fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n >= 0 {
            return Ok(n as usize);
        }
        let e = io::Error::last_os_error();
        if e.kind() == io::ErrorKind::WouldBlock || e.kind() == io::ErrorKind::Interrupted {
            Ok(0)
        } else {
            Err(e)
        }
    }

    /// Writes `bytes` without blocking; returns how many were written (fewer if the line is full).
    pub fn write_nonblocking(&mut self, bytes: &[u8]) -> io::Result<usize> {
        // SAFETY: `bytes` is a valid readable buffer of `bytes.len()` bytes.
        let n = unsafe { libc::write(self.fd(), bytes.as_ptr().cast(), bytes.len()) };
        if n >= 0 {
            return Ok(n as usize);
        }
        let e = io::Error::last_os_error();
        if e.kind() == io::ErrorKind::WouldBlock || e.kind() == io::ErrorKind::Interrupted {
            Ok(0)
        } else {
            Err(e)
        }
    }
}

impl Drop for Endpoint {
    fn drop(&mut self) {
        // unplugged: the stable path disappears like /dev/ttyACM0 does
        if let Some(link) = &self.link {
            let _ = std::fs::remove_file(link);
        }
    }
}
