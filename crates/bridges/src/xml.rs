//! What the XML bridges (ONVIF, CoT) share of reading XML with quick-xml.

/// A character reference or one of XML's five named entities, onto `text` (quick-xml hands
/// them apart from the text around them; an unknown name adds nothing).
pub(crate) fn push_reference(r: &quick_xml::events::BytesRef<'_>, text: &mut String) {
    if let Ok(Some(c)) = r.resolve_char_ref() {
        text.push(c);
        return;
    }
    text.push_str(match r.as_ref() {
        "amp" => "&",
        "lt" => "<",
        "gt" => ">",
        "quot" => "\"",
        "apos" => "'",
        _ => "",
    });
}
