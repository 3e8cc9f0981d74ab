pub fn probe() {
    let e = cel::parser::Parser::new().parse("a.b > 1.0 && c in [1,2]").unwrap();
    let _: &cel::common::ast::Expr = &e.expr;
    println!("{:?}", e);
}
