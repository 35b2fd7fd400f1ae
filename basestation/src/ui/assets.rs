//! The pages and their scripts and styles, compiled into the binary: small
//! hand-written files under `assets/`, no build step, nothing fetched from elsewhere.

/// The mission view.
pub(super) const INDEX_HTML: &str = include_str!("assets/index.html");
/// The astronaut's panel.
pub(super) const ASTRONAUT_HTML: &str = include_str!("assets/astronaut.html");

/// `/assets/NAME`: (name, content type, body).
const FILES: &[(&str, &str, &str)] = &[
    (
        "style.css",
        "text/css; charset=utf-8",
        include_str!("assets/style.css"),
    ),
    (
        "common.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/common.js"),
    ),
    (
        "mission.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/mission.js"),
    ),
    (
        "astronaut.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/astronaut.js"),
    ),
];

/// The content type and body of asset `name`.
pub(super) fn find(name: &str) -> Option<(&'static str, &'static str)> {
    FILES
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, mime, body)| (*mime, *body))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_a_page_names_is_served() {
        for page in [INDEX_HTML, ASTRONAUT_HTML] {
            for part in page.split("/assets/").skip(1) {
                let name: String = part.chars().take_while(|c| *c != '"').collect();
                assert!(find(&name).is_some(), "{name}");
            }
        }
        assert!(find("../mod.rs").is_none());
    }

    #[test]
    fn the_pages_load_nothing_from_elsewhere() {
        for (name, _, body) in FILES {
            // The SVG namespace is a name, not an address that is fetched.
            let body = body.replace("\"http://www.w3.org/2000/svg\"", "");
            assert!(
                !body.contains("http://") && !body.contains("https://"),
                "{name}"
            );
        }
        for page in [INDEX_HTML, ASTRONAUT_HTML] {
            assert!(!page.contains("http://") && !page.contains("https://"));
        }
    }
}
