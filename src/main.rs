fn main() {
    std::process::exit(lfdpipe::cli::main());
}
