//! LZF decompression (the codec of PCD `binary_compressed`), written out here
//! so that the output size is the caller's bound, never the stream's claim.

/// Decompresses `input` into exactly `expected_len` bytes.
///
/// Fails (with a description) when the stream is malformed, refers before the
/// start of the output, or would produce more or fewer bytes than expected.
pub(crate) fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>, String> {
    let mut out: Vec<u8> = Vec::with_capacity(expected_len);
    let mut i = 0;
    while i < input.len() {
        let ctrl = input[i] as usize;
        i += 1;
        if ctrl < 32 {
            // Literal run of ctrl + 1 bytes.
            let len = ctrl + 1;
            if i + len > input.len() {
                return Err(format!(
                    "literal run of {len} bytes past the end of the stream"
                ));
            }
            if out.len() + len > expected_len {
                return Err(format!(
                    "stream expands past the declared {expected_len} bytes"
                ));
            }
            out.extend_from_slice(&input[i..i + len]);
            i += len;
        } else {
            // Back reference.
            let mut len = ctrl >> 5;
            if len == 7 {
                let Some(&extra) = input.get(i) else {
                    return Err("back reference cut off".into());
                };
                len += extra as usize;
                i += 1;
            }
            len += 2;
            let Some(&low) = input.get(i) else {
                return Err("back reference cut off".into());
            };
            i += 1;
            let distance = ((ctrl & 0x1f) << 8) + low as usize + 1;
            if distance > out.len() {
                return Err(format!(
                    "back reference {distance} bytes before the start of the output"
                ));
            }
            if out.len() + len > expected_len {
                return Err(format!(
                    "stream expands past the declared {expected_len} bytes"
                ));
            }
            let start = out.len() - distance;
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != expected_len {
        return Err(format!(
            "stream ends after {} of the declared {expected_len} bytes",
            out.len()
        ));
    }
    Ok(out)
}

/// The most bytes an LZF stream of `compressed_len` bytes can produce: a
/// three-byte back reference yields at most 264 bytes.
pub(crate) fn max_expansion(compressed_len: usize) -> usize {
    compressed_len.saturating_mul(88).saturating_add(32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literal_and_backref() {
        // "abcabcabc": literal "abc", then back reference len 6 distance 3.
        let stream = [2u8, b'a', b'b', b'c', (4 << 5), 2];
        assert_eq!(decompress(&stream, 9).unwrap(), b"abcabcabc");
    }

    #[test]
    fn rejects_reference_before_start() {
        let stream = [0u8, b'a', (1 << 5), 5];
        assert!(decompress(&stream, 4)
            .unwrap_err()
            .contains("before the start"));
    }

    #[test]
    fn rejects_wrong_length() {
        let stream = [2u8, b'a', b'b', b'c'];
        assert!(decompress(&stream, 2).is_err());
        assert!(decompress(&stream, 4).is_err());
    }
}
