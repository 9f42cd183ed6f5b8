//! A reader of the SVGs Volley writes (the tests' own, so that they check
//! the files as a reader sees them): elements with their attributes, the
//! enclosing groups' classes and data mappings, and the text of `<text>`.
#![allow(dead_code)]

use std::collections::HashMap;

#[derive(Debug, Clone)]
pub struct El {
    pub name: String,
    pub attrs: HashMap<String, String>,
    /// The `class` of every enclosing `<g>`, innermost last.
    pub groups: Vec<String>,
    /// Attributes of the innermost enclosing `<g>` that has `data-x`.
    pub frame: Option<(String, String)>,
    pub text: String,
}

impl El {
    pub fn attr(&self, k: &str) -> &str {
        self.attrs.get(k).map_or("", String::as_str)
    }
    pub fn class(&self) -> &str {
        self.attr("class")
    }
    pub fn has_class(&self, c: &str) -> bool {
        self.class().split(' ').any(|x| x == c)
    }
    pub fn num(&self, k: &str) -> f64 {
        self.attr(k)
            .parse()
            .unwrap_or_else(|_| panic!("{}: {k} = {:?}", self.name, self.attr(k)))
    }
    pub fn points(&self) -> Vec<(f64, f64)> {
        self.attr("points")
            .split(' ')
            .filter(|p| !p.is_empty())
            .map(|p| {
                let (x, y) = p.split_once(',').expect("x,y");
                (x.parse().expect("x"), y.parse().expect("y"))
            })
            .collect()
    }
    /// The data mapping of its frame: (lo, hi, a, b) for x and y.
    pub fn scales(&self) -> ([f64; 4], [f64; 4]) {
        let (x, y) = self.frame.as_ref().expect("inside a frame");
        let p = |s: &str| -> [f64; 4] {
            let v: Vec<f64> = s.split(' ').map(|v| v.parse().expect("a number")).collect();
            [v[0], v[1], v[2], v[3]]
        };
        (p(x), p(y))
    }
}

pub struct Svg {
    pub text: String,
    pub els: Vec<El>,
}

pub fn to_px(s: &[f64; 4], v: f64) -> f64 {
    s[2] + (v - s[0]) / (s[1] - s[0]) * (s[3] - s[2])
}

pub fn from_px(s: &[f64; 4], p: f64) -> f64 {
    s[0] + (p - s[2]) / (s[3] - s[2]) * (s[1] - s[0])
}

impl Svg {
    pub fn parse(text: &str) -> Self {
        assert!(text.starts_with("<svg"), "not an SVG");
        assert!(text.trim_end().ends_with("</svg>"), "not closed");
        let mut els = Vec::new();
        let mut groups: Vec<(String, Option<(String, String)>)> = Vec::new();
        let mut rest = text;
        while let Some(i) = rest.find('<') {
            rest = &rest[i + 1..];
            if let Some(r) = rest.strip_prefix('/') {
                let end = r.find('>').expect("end of a closing tag");
                if r[..end].trim() == "g" {
                    groups.pop().expect("balanced <g>");
                }
                rest = &r[end + 1..];
                continue;
            }
            let end = rest.find('>').expect("end of a tag");
            let tag = &rest[..end];
            let self_closing = tag.ends_with('/');
            let tag = tag.trim_end_matches('/');
            let (name, mut body) = tag.split_once(' ').unwrap_or((tag, ""));
            let mut attrs = HashMap::new();
            while let Some(eq) = body.find("=\"") {
                let key = body[..eq].trim().to_owned();
                let after = &body[eq + 2..];
                let close = after.find('"').expect("a closing quote");
                attrs.insert(key, after[..close].to_owned());
                body = &after[close + 1..];
            }
            rest = &rest[end + 1..];
            let text = if name == "text" {
                let close = rest.find("</text>").expect("</text>");
                rest[..close].to_owned()
            } else {
                String::new()
            };
            let frame = groups.iter().rev().find_map(|g| g.1.clone());
            let el = El {
                name: name.to_owned(),
                groups: groups.iter().map(|g| g.0.clone()).collect(),
                frame,
                attrs,
                text,
            };
            if name == "g" && !self_closing {
                let f = el
                    .attrs
                    .get("data-x")
                    .zip(el.attrs.get("data-y"))
                    .map(|(x, y)| (x.clone(), y.clone()));
                groups.push((el.class().to_owned(), f));
            }
            els.push(el);
        }
        assert!(groups.is_empty(), "unclosed <g>");
        assert!(
            !text.contains("NaN") && !text.contains("inf"),
            "a non-finite number"
        );
        Self {
            text: text.to_owned(),
            els,
        }
    }

    pub fn all(&self, name: &str, class: &str) -> Vec<&El> {
        self.els
            .iter()
            .filter(|e| e.name == name && (class.is_empty() || e.has_class(class)))
            .collect()
    }

    /// Elements inside plot areas (not the legend).
    pub fn plotted(&self, name: &str, class: &str) -> Vec<&El> {
        self.all(name, class)
            .into_iter()
            .filter(|e| e.frame.is_some())
            .collect()
    }

    pub fn one(&self, name: &str, class: &str) -> &El {
        let found = self.plotted(name, class);
        assert_eq!(found.len(), 1, "one <{name} class={class}>");
        found[0]
    }

    pub fn texts(&self) -> Vec<&El> {
        self.all("text", "")
    }
}

/// Hue of `#rrggbb`, degrees.
pub fn hue(hex: &str) -> f64 {
    let v = |i: usize| f64::from(u8::from_str_radix(&hex[i..i + 2], 16).expect("hex")) / 255.0;
    let (r, g, b) = (v(1), v(3), v(5));
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    assert!(c > 0.05, "{hex} is grey");
    let h = if max == r {
        ((g - b) / c).rem_euclid(6.0)
    } else if max == g {
        (b - r) / c + 2.0
    } else {
        (r - g) / c + 4.0
    };
    h * 60.0
}

pub fn hue_gap(a: &str, b: &str) -> f64 {
    let d = (hue(a) - hue(b)).abs();
    d.min(360.0 - d)
}
