fn main() {
    println!("facesynth: not yet implemented");
}
