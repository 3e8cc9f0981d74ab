//! ONVIF Profile M / S analytics metadata (`tt:MetadataStream` → `tt:VideoAnalytics` →
//! `tt:Frame` → `tt:Object` → `tt:Appearance` with `tt:Shape` and `tt:Class`), parsed
//! namespace-aware with `quick-xml`: elements count by their namespace
//! (`http://www.onvif.org/ver10/schema`), whatever prefix a camera uses.
//!
//! The camera's time (`UtcTime`) and our ingest time are kept apart: the detections carry
//! the former, the caller stamps the latter. Mapping a detection to an EO observation needs
//! the camera's pose; [`observation`] geolocates to first order from where the gimbal points.

use agents::obs::{EoClass, EoReport};
use quick_xml::events::{BytesStart, BytesText, Event};
use quick_xml::name::ResolveResult;
use quick_xml::reader::NsReader;
use quick_xml::writer::Writer;
use quick_xml::XmlVersion;
use serde::Serialize;
use std::fmt;
use tbcspn::Position;

pub const TT: &str = "http://www.onvif.org/ver10/schema";

/// One analysed object.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Detection {
    pub object_id: String,
    /// Normalised frame coordinates ([-1, 1], origin at the centre, y up).
    pub bbox: Option<[f64; 4]>,
    pub center: Option<(f64, f64)>,
    /// Class candidates: ONVIF type and likelihood, as the camera listed them.
    pub classes: Vec<(String, f64)>,
}

/// One analysed video frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Frame {
    /// Camera time, seconds since the Unix epoch (from `UtcTime`).
    pub camera_time_s: f64,
    pub source: Option<String>,
    pub objects: Vec<Detection>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum OnvifError {
    /// Not well-formed XML, at byte `at`.
    Xml { at: u64, why: String },
    /// A frame without a readable `UtcTime`.
    Time { value: String },
    /// No `tt:MetadataStream` root in the ONVIF namespace.
    NotMetadata,
}

impl fmt::Display for OnvifError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OnvifError::Xml { at, why } => write!(f, "XML at byte {at}: {why}"),
            OnvifError::Time { value } => {
                write!(f, "UtcTime {value:?} is not an xs:dateTime in UTC")
            }
            OnvifError::NotMetadata => {
                write!(f, "no tt:MetadataStream in the ONVIF schema namespace")
            }
        }
    }
}

impl std::error::Error for OnvifError {}

/// `YYYY-MM-DDThh:mm:ss[.fff]Z` (or `+00:00`) to seconds since the Unix epoch. The calendar
/// is the `time` crate's RFC 3339 reader: 2024-02-31 is refused, not read as March 2.
pub fn utc_seconds(s: &str) -> Option<f64> {
    s.strip_suffix('Z').or_else(|| s.strip_suffix("+00:00"))?;
    let t = time::OffsetDateTime::parse(s, &time::format_description::well_known::Rfc3339).ok()?;
    // xs:dateTime allows any year; a camera's clock does not: four digits, or it is wrong.
    if !(1..=9999).contains(&t.year()) {
        return None;
    }
    Some(t.unix_timestamp_nanos() as f64 / 1e9)
}

fn attr(e: &BytesStart<'_>, name: &str) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.local_name().as_ref() == name)
        .and_then(|a| {
            a.normalized_value(XmlVersion::Implicit1_0)
                .ok()
                .map(|v| v.into_owned())
        })
}

fn num(e: &BytesStart<'_>, name: &str) -> Option<f64> {
    attr(e, name)
        .and_then(|v| v.trim().parse().ok())
        .filter(|x: &f64| x.is_finite())
}

/// An object's bounding box or centre of gravity, when the element has all its numbers.
fn shape(o: &mut Detection, e: &BytesStart<'_>) {
    if e.local_name().as_ref() == "BoundingBox" {
        if let (Some(l), Some(t), Some(r), Some(b)) = (
            num(e, "left"),
            num(e, "top"),
            num(e, "right"),
            num(e, "bottom"),
        ) {
            o.bbox = Some([l, t, r, b]);
        }
    } else if let (Some(x), Some(y)) = (num(e, "x"), num(e, "y")) {
        o.center = Some((x, y));
    }
}

/// Parses one metadata document into its frames.
pub fn parse(xml: &str) -> Result<Vec<Frame>, OnvifError> {
    let mut r = NsReader::from_str(xml);
    r.config_mut().trim_text(true);
    let mut frames = Vec::new();
    let mut root = false;
    let mut frame: Option<Frame> = None;
    let mut object: Option<Detection> = None;
    let mut type_likelihood: Option<f64> = None;
    let mut in_type = false;
    let mut type_text = String::new();
    loop {
        let at = r.buffer_position();
        let (ns, ev) = r.read_resolved_event().map_err(|e| OnvifError::Xml {
            at,
            why: e.to_string(),
        })?;
        let tt = matches!(ns, ResolveResult::Bound(n) if n.as_ref() == TT);
        match ev {
            Event::Start(ref e) | Event::Empty(ref e) if tt => {
                let local = e.local_name();
                match local.as_ref() {
                    "MetadataStream" => root = true,
                    "Frame" => {
                        let t = attr(e, "UtcTime").unwrap_or_default();
                        let camera_time_s = utc_seconds(&t).ok_or(OnvifError::Time { value: t })?;
                        frame = Some(Frame {
                            camera_time_s,
                            source: attr(e, "Source"),
                            objects: Vec::new(),
                        });
                    }
                    "Object" => {
                        object = Some(Detection {
                            object_id: attr(e, "ObjectId").unwrap_or_default(),
                            bbox: None,
                            center: None,
                            classes: Vec::new(),
                        })
                    }
                    "BoundingBox" | "CenterOfGravity" => {
                        if let Some(o) = object.as_mut() {
                            shape(o, e);
                        }
                    }
                    "Type" => {
                        in_type = matches!(ev, Event::Start(_));
                        type_text.clear();
                        type_likelihood = num(e, "Likelihood");
                    }
                    // Profile S cameras list candidates as ClassCandidate/Type + Likelihood.
                    "Likelihood" => {}
                    _ => {}
                }
            }
            Event::Text(t) if in_type => {
                type_text.push_str(&t.xml_content(XmlVersion::Implicit1_0));
            }
            // Entity and character references arrive apart from the text around them.
            Event::GeneralRef(r) if in_type => crate::xml::push_reference(&r, &mut type_text),
            Event::End(ref e) if tt => match e.local_name().as_ref() {
                "Type" => {
                    in_type = false;
                    if let Some(o) = object.as_mut() {
                        o.classes.push((
                            std::mem::take(&mut type_text),
                            type_likelihood.unwrap_or(0.0),
                        ));
                    }
                }
                "Object" => {
                    if let (Some(f), Some(o)) = (frame.as_mut(), object.take()) {
                        f.objects.push(o);
                    }
                }
                "Frame" => frames.extend(frame.take()),
                _ => {}
            },
            Event::Eof => break,
            _ => {}
        }
    }
    if !root {
        return Err(OnvifError::NotMetadata);
    }
    Ok(frames)
}

/// Our class for an ONVIF type string (case-insensitive). ONVIF's own vocabulary has no
/// drone; analytics that detect them report `UAV` or `Drone` (ours accept both).
pub fn class_of(onvif_type: &str) -> EoClass {
    match onvif_type.to_ascii_lowercase().as_str() {
        "uav" | "drone" | "smalluav" | "small_uav" => EoClass::SmallUav,
        "animal" | "bird" => EoClass::Bird,
        "aircraft" | "airplane" => EoClass::Aircraft,
        "boat" | "vessel" | "watercraft" => EoClass::Boat,
        _ => EoClass::Unknown,
    }
}

/// Where a gimballed camera is and looks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CameraPose {
    pub platform: Position,
    /// The point the optical axis passes through (the cue the gimbal was pointed at).
    pub aim: Position,
    pub hfov_deg: f64,
    pub vfov_deg: f64,
}

/// An EO observation of a detection: its best class, and a first-order geolocation — the aim
/// point moved across the image plane by the detection's centre, at the aim's range.
pub fn observation(d: &Detection, pose: &CameraPose, camera: &str) -> EoReport {
    let (class, likelihood) = d
        .classes
        .iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or((EoClass::Unknown, 0.0), |(t, l)| (class_of(t), *l));
    let (cx, cy) = d
        .center
        .or(d.bbox.map(|b| ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0)))
        .unwrap_or((0.0, 0.0));
    let (de, dn, du) = (
        pose.aim.e_m - pose.platform.e_m,
        pose.aim.n_m - pose.platform.n_m,
        pose.aim.u_m - pose.platform.u_m,
    );
    let range = (de * de + dn * dn + du * du).sqrt();
    let ground = (de * de + dn * dn).sqrt().max(1e-9);
    // Right of the optical axis (horizontal), and up.
    let (re, rn) = (dn / ground, -de / ground);
    let half_w = range * (pose.hfov_deg.to_radians() / 2.0).tan();
    let half_h = range * (pose.vfov_deg.to_radians() / 2.0).tan();
    EoReport {
        sensor: camera.to_string(),
        platform: pose.platform,
        class,
        likelihood,
        geolocated: Position {
            e_m: pose.aim.e_m + cx * half_w * re,
            n_m: pose.aim.n_m + cx * half_w * rn,
            u_m: pose.aim.u_m + cy * half_h,
        },
    }
}

/// Seconds since the Unix epoch as `YYYY-MM-DDThh:mm:ss.fffZ` (milliseconds, as cameras send).
pub fn utc_string(t: f64) -> String {
    let ms = (t * 1000.0).round() as i64;
    let Ok(d) = time::OffsetDateTime::from_unix_timestamp_nanos(i128::from(ms) * 1_000_000) else {
        // Beyond the calendar (±9999 years): no camera says that; the epoch stands in.
        return "1970-01-01T00:00:00.000Z".into();
    };
    format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z",
        d.year(),
        u8::from(d.month()),
        d.day(),
        d.hour(),
        d.minute(),
        d.second(),
        d.millisecond()
    )
}

/// Frames as a `tt:MetadataStream` document ([`parse`] reads it back), written by
/// quick-xml's writer (which escapes text and attribute values).
pub fn to_xml(frames: &[Frame]) -> String {
    let mut w = Writer::new(Vec::new());
    // Writing into a Vec cannot fail; an error here would be quick-xml's own.
    let _ = write_stream(&mut w, frames);
    String::from_utf8(w.into_inner()).unwrap_or_default()
}

fn write_stream(w: &mut Writer<Vec<u8>>, frames: &[Frame]) -> std::io::Result<()> {
    w.create_element("tt:MetadataStream")
        .with_attribute(("xmlns:tt", TT))
        .write_inner_content(|w| {
            w.create_element("tt:VideoAnalytics")
                .write_inner_content(|w| frames.iter().try_for_each(|f| write_frame(w, f)))?;
            Ok(())
        })?;
    Ok(())
}

fn write_frame(w: &mut Writer<Vec<u8>>, f: &Frame) -> std::io::Result<()> {
    let utc = utc_string(f.camera_time_s);
    let mut frame = w
        .create_element("tt:Frame")
        .with_attribute(("UtcTime", utc.as_str()));
    if let Some(source) = &f.source {
        frame = frame.with_attribute(("Source", source.as_str()));
    }
    frame.write_inner_content(|w| f.objects.iter().try_for_each(|o| write_object(w, o)))?;
    Ok(())
}

fn write_object(w: &mut Writer<Vec<u8>>, o: &Detection) -> std::io::Result<()> {
    w.create_element("tt:Object")
        .with_attribute(("ObjectId", o.object_id.as_str()))
        .write_inner_content(|w| {
            w.create_element("tt:Appearance").write_inner_content(|w| {
                if o.bbox.is_some() || o.center.is_some() {
                    w.create_element("tt:Shape").write_inner_content(|w| {
                        if let Some([l, t, r, b]) = o.bbox {
                            let [l, t, r, b] = [l, t, r, b].map(|x| x.to_string());
                            w.create_element("tt:BoundingBox")
                                .with_attributes([
                                    ("left", l.as_str()),
                                    ("top", t.as_str()),
                                    ("right", r.as_str()),
                                    ("bottom", b.as_str()),
                                ])
                                .write_empty()?;
                        }
                        if let Some((cx, cy)) = o.center {
                            let (cx, cy) = (cx.to_string(), cy.to_string());
                            w.create_element("tt:CenterOfGravity")
                                .with_attributes([("x", cx.as_str()), ("y", cy.as_str())])
                                .write_empty()?;
                        }
                        Ok(())
                    })?;
                }
                if !o.classes.is_empty() {
                    w.create_element("tt:Class").write_inner_content(|w| {
                        for (c, l) in &o.classes {
                            let l = l.to_string();
                            w.create_element("tt:Type")
                                .with_attribute(("Likelihood", l.as_str()))
                                .write_text_content(BytesText::new(c))?;
                        }
                        Ok(())
                    })?;
                }
                Ok(())
            })?;
            Ok(())
        })?;
    Ok(())
}
