//! `fmuResourceLocation`: a `file:` URI (`file:/p`, `file:///p`, `file://localhost/p`,
//! percent-encoded) to a local path. On Windows also the forms Windows hosts pass: a drive
//! (`file:///C:/p`, `file:/C:/p`, `file:C:/p`, `file://C:/p`), a UNC share
//! (`file://server/share/p`) and backslashes for slashes (hosts that paste a native path in).
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Platform {
    Unix,
    Windows,
}

const PLATFORM: Platform = if cfg!(windows) { Platform::Windows } else { Platform::Unix };

pub fn resource_path(uri: &str) -> Result<PathBuf, String> {
    parse(uri, PLATFORM).map(PathBuf::from)
}

/// The path for `uri` as the platform writes it; pure, so that both platforms' rules are
/// tested on either.
fn parse(uri: &str, platform: Platform) -> Result<String, String> {
    let rest = uri
        .strip_prefix("file:")
        .ok_or_else(|| format!("fmuResourceLocation = \"{uri}\" is not a file: URI"))?;
    // A backslash is a separator on Windows, a file name character elsewhere.
    let rest = if platform == Platform::Windows { rest.replace('\\', "/") } else { rest.to_string() };
    let (host, path) = match rest.strip_prefix("//") {
        Some(after) => after.split_at(after.find('/').unwrap_or(after.len())),
        None => ("", rest.as_str()),
    };
    let local = host.is_empty() || host.eq_ignore_ascii_case("localhost");
    let not_absolute = || format!("fmuResourceLocation = \"{uri}\" is not an absolute path");
    if platform == Platform::Unix {
        if !local {
            return Err(format!("fmuResourceLocation = \"{uri}\" names the remote host \"{host}\""));
        }
        if !path.starts_with('/') {
            return Err(not_absolute());
        }
    }
    if malformed_escape(path) {
        return Err(format!("fmuResourceLocation = \"{uri}\" has a malformed percent escape"));
    }
    let path = percent_encoding::percent_decode_str(path)
        .decode_utf8()
        .map_err(|_| format!("fmuResourceLocation = \"{uri}\": percent escapes are not UTF-8"))?;
    match platform {
        Platform::Unix => Ok(path.into_owned()),
        Platform::Windows => {
            let path = if starts_with_drive(host) {
                // file://C:/p: the drive taken for a host name.
                format!("{host}{path}")
            } else if !local {
                // file://server/share/p: the UNC path \\server\share\p.
                if path.trim_matches('/').is_empty() {
                    return Err(format!("fmuResourceLocation = \"{uri}\" names the server \"{host}\" but no share"));
                }
                format!("//{host}{path}")
            } else if path.starts_with("//") && !path.trim_matches('/').is_empty() {
                // file:////server/share/p: the UNC path after an empty host.
                path.into_owned()
            } else {
                // file:///C:/p, file:/C:/p, file:C:/p.
                let p = path.strip_prefix('/').filter(|p| starts_with_drive(p)).unwrap_or(&path);
                if !(starts_with_drive(p) && (p.len() == 2 || p[2..].starts_with('/'))) {
                    return Err(format!("{} (no drive letter or UNC share)", not_absolute()));
                }
                p.to_string()
            };
            Ok(path.replace('/', "\\"))
        }
    }
}

/// `C:` (a drive letter and a colon) at the start.
fn starts_with_drive(s: &str) -> bool {
    let b = s.as_bytes();
    b.len() >= 2 && b[0].is_ascii_alphabetic() && b[1] == b':'
}

/// `percent_decode` passes malformed escapes through; a URI with one is not what the host meant.
fn malformed_escape(path: &str) -> bool {
    let b = path.as_bytes();
    b.iter().enumerate().any(|(i, &c)| {
        c == b'%' && !(b.get(i + 1).is_some_and(u8::is_ascii_hexdigit) && b.get(i + 2).is_some_and(u8::is_ascii_hexdigit))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_forms_hosts_pass() {
        for uri in ["file:/tmp/a%20b/resources", "file:///tmp/a%20b/resources", "file://localhost/tmp/a%20b/resources"] {
            assert_eq!(resource_path(uri).unwrap(), PathBuf::from("/tmp/a b/resources"), "{uri}");
            assert_eq!(parse(uri, Platform::Unix).unwrap(), "/tmp/a b/resources", "{uri}");
        }
        assert_eq!(parse("file:///tmp/r/", Platform::Unix).unwrap(), "/tmp/r/");
        // On Unix a backslash is part of a file name.
        assert_eq!(parse("file:///tmp/a\\b", Platform::Unix).unwrap(), "/tmp/a\\b");
    }

    #[test]
    fn rejects_what_is_not_a_local_file() {
        for uri in ["http://x/y", "file://server/share", "file:relative", "file:///bad%2", "", "file:C:/x"] {
            assert!(parse(uri, Platform::Unix).is_err(), "{uri}");
        }
    }

    #[test]
    fn accepts_the_forms_windows_hosts_pass() {
        let dir = r"C:\Users\Gait Lab\FMU\resources";
        for uri in [
            "file:///C:/Users/Gait%20Lab/FMU/resources",
            "file:/C:/Users/Gait%20Lab/FMU/resources",
            "file://localhost/C:/Users/Gait%20Lab/FMU/resources",
            "file:C:/Users/Gait%20Lab/FMU/resources",
            "file://C:/Users/Gait%20Lab/FMU/resources",
            "file:///C%3A/Users/Gait%20Lab/FMU/resources",
            r"file:///C:\Users\Gait%20Lab\FMU\resources",
            r"file:/C:\Users\Gait Lab\FMU\resources",
            r"file:///C:/Users\Gait Lab/FMU\resources",
        ] {
            assert_eq!(parse(uri, Platform::Windows).unwrap(), dir, "{uri}");
        }
        assert_eq!(parse("file:///c:/r/", Platform::Windows).unwrap(), r"c:\r\");
        assert_eq!(parse("file:///D:", Platform::Windows).unwrap(), "D:");
        for uri in ["file://server/share/FMU%201/resources", r"file:\\server\share\FMU 1\resources", "file:////server/share/FMU%201/resources"] {
            assert_eq!(parse(uri, Platform::Windows).unwrap(), r"\\server\share\FMU 1\resources", "{uri}");
        }
    }

    #[test]
    fn rejects_what_windows_cannot_open() {
        for (uri, why) in [
            ("file:///tmp/resources", "no drive letter"),
            ("file:relative/resources", "not an absolute path"),
            ("file:///C:relative", "not an absolute path"),
            ("file://server", "no share"),
            ("file://server/", "no share"),
            ("file:///C:/bad%2", "malformed percent escape"),
            ("file:///C:/%FF%FE", "not UTF-8"),
            (r"C:\plain\path", "not a file: URI"),
        ] {
            let e = parse(uri, Platform::Windows).unwrap_err();
            assert!(e.contains(why) && e.contains(uri), "{uri}: {e}");
        }
    }
}
