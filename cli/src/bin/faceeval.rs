fn main() {
    println!("faceeval: not yet implemented");
}
