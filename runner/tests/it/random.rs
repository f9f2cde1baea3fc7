//! The guest's random stream is pinned (guest_sdk/ABI.md §5, "random"): `random_get` bytes are
//! checked against a ChaCha12 written here from RFC 7539's quarter-round, independent of the
//! `chacha20` crate the runner uses, so a dependency bump that changes what guests see (and
//! so breaks the replay of old receipts) fails here.

use sha2::{Digest, Sha256};

use crate::support;

/// "expand 32-byte k", the ChaCha constants (RFC 7539 §2.3).
const SIGMA: [u32; 4] = [0x6170_7865, 0x3320_646e, 0x7962_2d32, 0x6b20_6574];

/// RFC 7539 §2.1.
fn quarter_round(s: &mut [u32; 16], a: usize, b: usize, c: usize, d: usize) {
    s[a] = s[a].wrapping_add(s[b]);
    s[d] = (s[d] ^ s[a]).rotate_left(16);
    s[c] = s[c].wrapping_add(s[d]);
    s[b] = (s[b] ^ s[c]).rotate_left(12);
    s[a] = s[a].wrapping_add(s[b]);
    s[d] = (s[d] ^ s[a]).rotate_left(8);
    s[c] = s[c].wrapping_add(s[d]);
    s[b] = (s[b] ^ s[c]).rotate_left(7);
}

/// One ChaCha block of `rounds` rounds (RFC 7539 §2.3: column rounds and diagonal rounds
/// alternate, then the input state is added word by word). `tail` is state words 12..16.
fn block(key: &[u8; 32], tail: [u32; 4], rounds: usize) -> [u32; 16] {
    let mut input = [0u32; 16];
    input[..4].copy_from_slice(&SIGMA);
    for (w, k) in input[4..12].iter_mut().zip(key.chunks_exact(4)) {
        *w = u32::from_le_bytes([k[0], k[1], k[2], k[3]]);
    }
    input[12..].copy_from_slice(&tail);
    let mut s = input;
    for _ in 0..rounds / 2 {
        quarter_round(&mut s, 0, 4, 8, 12);
        quarter_round(&mut s, 1, 5, 9, 13);
        quarter_round(&mut s, 2, 6, 10, 14);
        quarter_round(&mut s, 3, 7, 11, 15);
        quarter_round(&mut s, 0, 5, 10, 15);
        quarter_round(&mut s, 1, 6, 11, 12);
        quarter_round(&mut s, 2, 7, 8, 13);
        quarter_round(&mut s, 3, 4, 9, 14);
    }
    for (o, i) in s.iter_mut().zip(input) {
        *o = o.wrapping_add(i);
    }
    s
}

/// What ABI.md says `random_get` returns, `n` bytes from the start of a run: key = the seed,
/// 64-bit block counter from 0 in words 12–13, stream id 0 in words 14–15, 12 rounds; each
/// byte is the least significant byte of the next keystream word.
fn reference_stream(seed: &[u8; 32], n: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(n);
    let mut counter: u64 = 0;
    while out.len() < n {
        let tail = [counter as u32, (counter >> 32) as u32, 0, 0];
        for w in block(seed, tail, 12) {
            if out.len() < n {
                out.push(w.to_le_bytes()[0]);
            }
        }
        counter += 1;
    }
    out
}

fn unhex(s: &str) -> Vec<u8> {
    hex::decode(s.split_whitespace().collect::<String>()).expect("hex")
}

#[test]
fn the_reference_block_function_meets_rfc_7539() {
    // RFC 7539 §2.3.2: key 00..1f, block count 1, nonce 00000009 0000004a 00000000.
    let key: [u8; 32] = std::array::from_fn(|i| i as u8);
    let out = block(&key, [1, 0x0900_0000, 0x4a00_0000, 0], 20);
    assert_eq!(
        out,
        [
            0xe4e7_f110,
            0x1559_3bd1,
            0x1fdd_0f50,
            0xc471_20a3,
            0xc7f4_d1c7,
            0x0368_c033,
            0x9aaa_2204,
            0x4e6c_d4c3,
            0x4664_82d2,
            0x09aa_9f07,
            0x05d7_c214,
            0xa202_8bd9,
            0xd19c_12b5,
            0xb94e_16de,
            0xe883_d0cb,
            0x4e3c_50a2,
        ]
    );
    // ChaCha12 with an all-zero key and IV, first keystream block (Strombergson,
    // draft-strombergson-chacha-test-vectors-01, TC1, 12 rounds).
    let ks: Vec<u8> = block(&[0; 32], [0; 4], 12)
        .iter()
        .flat_map(|w| w.to_le_bytes())
        .collect();
    assert_eq!(
        ks,
        unhex(
            "9bf49a6a0755f953811fce125f2683d50429c3bb49e074147e0089a52eae155f
             0564f879d27ae3c02ce82834acfa8c793a629f2ca0de6919610be82f411326be"
        )
    );
}

#[test]
fn the_stream_for_a_known_seed_is_pinned() {
    // Seed 00 01 02 … 1f: the first 64 bytes `random_get` gives a guest whose seed this is.
    let seed: [u8; 32] = std::array::from_fn(|i| i as u8);
    assert_eq!(
        reference_stream(&seed, 64),
        unhex(PINNED_FOR_SEED_00_1F),
        "the reference stream changed"
    );
}

/// The first 64 bytes for seed `00 01 … 1f` (computed with [`reference_stream`], and again
/// with a separate Python ChaCha12 when this test was written).
const PINNED_FOR_SEED_00_1F: &str = "
    f2d144d749c2e9d959c2298561e6e546 6c83db3d352e047e22580d15d9487fe7
    feca4c7903960274b3bc4417113002cc 45ababa4503b189be6d539cb13577921";

/// Calls `random_get` for 40 bytes, then 24 more (the stream goes on across calls), and
/// writes the 64 bytes raw to stdout (not a plan, so the outcome is `invalid-output`; the
/// report keeps the stdout bytes).
const RANDOM_64: &str = r#"
(module
  (import "wasi_snapshot_preview1" "random_get" (func $random_get (param i32 i32) (result i32)))
  (import "wasi_snapshot_preview1" "fd_write" (func $fd_write (param i32 i32 i32 i32) (result i32)))
  (memory (export "memory") 1)
  (func (export "_start")
    (if (call $random_get (i32.const 1024) (i32.const 40)) (then unreachable))
    (if (call $random_get (i32.const 1064) (i32.const 24)) (then unreachable))
    (i32.store (i32.const 16) (i32.const 1024))
    (i32.store (i32.const 20) (i32.const 64))
    (drop (call $fd_write (i32.const 1) (i32.const 16) (i32.const 1) (i32.const 24)))))
"#;

#[test]
fn random_get_returns_the_documented_chacha12_stream() {
    let module = wat::parse_str(RANDOM_64).expect("wat");
    let request = support::request();
    let report = support::runner()
        .run_wasm(&module, &request)
        .expect("run is not a host error");
    assert_eq!(
        report.stdout.len(),
        64,
        "{:?}: {}",
        report.outcome,
        report.detail
    );
    // The seed exactly as ABI.md §5 states it, from the digests the report records.
    let module_digest = format!("sha256:{}", hex::encode(Sha256::digest(&module)));
    let request_digest = format!("sha256:{}", hex::encode(Sha256::digest(&request)));
    assert_eq!(report.module_digest, module_digest);
    assert_eq!(report.request_digest, request_digest);
    let mut h = Sha256::new();
    h.update(b"airlock-random/v1\n");
    h.update(module_digest.as_bytes());
    h.update(b"\n");
    h.update(request_digest.as_bytes());
    let seed: [u8; 32] = h.finalize().into();
    assert_eq!(
        hex::encode(&report.stdout),
        hex::encode(reference_stream(&seed, 64)),
        "random_get no longer returns the documented stream (ABI.md §5): old receipts would not replay"
    );
}
