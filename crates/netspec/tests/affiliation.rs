//! A place's declared affiliation: read from the net file, refused with its position when it
//! is not one of the six.

#[test]
fn a_place_declares_its_affiliation_and_a_strange_one_is_refused_where_it_stands() {
    let net = |a: &str| {
        format!(
            "[net]\nname = \"n\"\n\n[[place]]\nname = \"p\"\ntopics = [\"t\"]\naffiliation = \"{a}\"\n\n[[place]]\nname = \"q\"\n\n[[transition]]\nname = \"t1\"\ninputs = [{{ place = \"p\", var = \"x\" }}]\n[[transition.output]]\nplace = \"q\"\nlabel = \"L\"\nsource = \"c\"\nttl_s = 1.0\nconfidence = \"x.confidence\"\n"
        )
    };
    let ok = netspec::parse_net("n.toml", &net("suspect")).expect("a net");
    assert_eq!(
        ok.places[0].affiliation,
        Some(netspec::Affiliation::Suspect)
    );
    assert_eq!(ok.places[1].affiliation, None);
    let bad = netspec::parse_net("n.toml", &net("maybe")).expect_err("refused");
    let text = bad.to_string();
    assert!(
        text.contains("unknown affiliation \"maybe\"") && text.contains("n.toml:7"),
        "{text}"
    );
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../nets/coastal.toml"
    ))
    .expect("the coastal net");
    let coastal = netspec::parse_net("nets/coastal.toml", &text).expect("coastal");
    let of = |name: &str| {
        coastal
            .places
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| p.affiliation)
    };
    assert_eq!(of("confirmed_threat"), Some(netspec::Affiliation::Hostile));
    assert_eq!(of("candidate_target"), Some(netspec::Affiliation::Suspect));
    assert_eq!(of("civilian_traffic"), Some(netspec::Affiliation::Neutral));
}
