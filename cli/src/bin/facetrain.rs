fn main() {
    println!("facetrain: not yet implemented");
}
