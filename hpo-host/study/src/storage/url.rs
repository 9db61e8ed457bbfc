//! Where a study is stored: parsing a `--storage` value (a SQLite path or a `postgres://` URL)
//! and redacting passwords from every location that is logged or displayed.

use std::path::PathBuf;

/// Where a study is stored, parsed from `--storage` (or `EGODRIVE_STORAGE`).
#[derive(Clone, PartialEq, Eq)]
pub enum StorageUrl {
    /// A SQLite file: a plain path or `sqlite://PATH`.
    Sqlite(PathBuf),
    /// A PostgreSQL server: `postgres://[user[:password]@]host[:port]/db[?…]`; the parts left
    /// out come from `PGHOST`, `PGPORT`, `PGUSER`, `PGPASSWORD`, `PGDATABASE`.
    Postgres(String),
}

impl std::fmt::Debug for StorageUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self}")
    }
}

/// Displays the location with any password replaced by `***`.
impl std::fmt::Display for StorageUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StorageUrl::Sqlite(p) => write!(f, "{}", p.display()),
            StorageUrl::Postgres(url) => f.write_str(&redact_url(url)),
        }
    }
}

impl StorageUrl {
    /// Parses a `--storage` value.
    pub fn parse(s: &str) -> Self {
        if s.starts_with("postgres://") || s.starts_with("postgresql://") {
            StorageUrl::Postgres(s.to_owned())
        } else if let Some(path) = s.strip_prefix("sqlite://") {
            StorageUrl::Sqlite(PathBuf::from(path))
        } else {
            StorageUrl::Sqlite(PathBuf::from(s))
        }
    }

    /// `--storage` if given, else `EGODRIVE_STORAGE` if set.
    pub fn from_arg_or_env(arg: Option<&str>) -> Option<Self> {
        match arg {
            Some(s) => Some(Self::parse(s)),
            None => std::env::var("EGODRIVE_STORAGE").ok().filter(|s| !s.is_empty()).map(|s| Self::parse(&s)),
        }
    }

    /// Whether several machines can share it.
    pub fn is_shared(&self) -> bool {
        matches!(self, StorageUrl::Postgres(_))
    }
}

/// Replaces the password of a connection string with `***`: the `user:password@` part of a
/// URL, a `password=` query parameter, and a `password=` key of the key-value form. Use it for
/// every URL that is logged or displayed.
pub fn redact_url(url: &str) -> String {
    let mut out = url.to_owned();
    if let Some(scheme_end) = out.find("://") {
        let rest_start = scheme_end + 3;
        let authority_end = out[rest_start..].find(['/', '?', '#']).map(|i| rest_start + i).unwrap_or(out.len());
        if let Some(at) = out[rest_start..authority_end].rfind('@') {
            let userinfo = &out[rest_start..rest_start + at];
            if let Some(colon) = userinfo.find(':') {
                let from = rest_start + colon + 1;
                let to = rest_start + at;
                out.replace_range(from..to, "***");
            }
        }
    }
    // `password=…` in a query string or in the key-value form.
    let mut result = String::with_capacity(out.len());
    let mut rest = out.as_str();
    while let Some(i) = rest.to_ascii_lowercase().find("password=") {
        let boundary = i == 0 || matches!(rest.as_bytes()[i - 1], b'?' | b'&' | b' ' | b'\t');
        let value_start = i + "password=".len();
        result.push_str(&rest[..value_start]);
        rest = &rest[value_start..];
        if boundary {
            let end = if let Some(quoted) = rest.strip_prefix('\'') {
                quoted.find('\'').map(|j| j + 2).unwrap_or(rest.len())
            } else {
                rest.find(['&', ' ', '#']).unwrap_or(rest.len())
            };
            result.push_str("***");
            rest = &rest[end..];
        }
    }
    result.push_str(rest);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_are_redacted_from_every_url_form() {
        assert_eq!(
            redact_url("postgres://alice:s3cr%40t@db.example:5432/hpo"),
            "postgres://alice:***@db.example:5432/hpo"
        );
        assert_eq!(redact_url("postgresql://alice@db/hpo"), "postgresql://alice@db/hpo");
        assert_eq!(
            redact_url("postgres://db/hpo?user=a&password=s3cret&sslmode=disable"),
            "postgres://db/hpo?user=a&password=***&sslmode=disable"
        );
        assert_eq!(redact_url("host=db user=a password=s3cret dbname=hpo"), "host=db user=a password=*** dbname=hpo");
        assert_eq!(redact_url("host=db password='s3 cret' dbname=hpo"), "host=db password=*** dbname=hpo");
        assert_eq!(redact_url("postgres://a:p@ss:w@rd@h/db"), "postgres://a:***@h/db");
        let url = StorageUrl::parse("postgres://alice:s3cret@db/hpo");
        assert!(url.is_shared());
        assert_eq!(
            (url.to_string(), format!("{url:?}")),
            ("postgres://alice:***@db/hpo".into(), "postgres://alice:***@db/hpo".into())
        );
        assert_eq!(StorageUrl::parse("runs/s.sqlite"), StorageUrl::Sqlite("runs/s.sqlite".into()));
        assert_eq!(StorageUrl::parse("sqlite:///tmp/s.sqlite"), StorageUrl::Sqlite("/tmp/s.sqlite".into()));
    }
}
