//! Clean errors (issue 13, finding 8): a Join stream that receives an
//! undecodable or oversized message ends with that status, not OK.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use bytes::Bytes;
use sim_proto::service_names::SESSION;
use sim_tests::raw;
use sim_tests::*;
use tonic::Code;

#[tokio::test]
async fn a_join_stream_ends_with_the_status_of_a_bad_message() {
    // A small message limit keeps the oversized case cheap.
    let sb = Sandbox::start_with(&["--max-message-bytes", "65536"]).await;
    site(&sb, "s").await;
    let tok = sb.token(sim_proto::v1::Role::Inspector, &["s"]).await;
    let wait = Duration::from_secs(10);
    // Field 1 (hello) announced with a length far beyond the bytes sent.
    let undecodable = Bytes::from_static(&[0x0a, 0xff, 0xff, 0x03, 0x01]);
    let o = raw::call(&sb.channel, Some(&tok), SESSION, "Join", vec![undecodable], wait).await;
    assert_eq!(o.code, Code::InvalidArgument, "{o:?}");
    assert!(o.message.len() < 300, "{o:?}");
    // Invalid UTF-8 in a string field (hello.inspection).
    let bad_utf8 = Bytes::from_static(&[0x0a, 0x04, 0x0a, 0x02, 0xc3, 0x28]);
    let o = raw::call(&sb.channel, Some(&tok), SESSION, "Join", vec![bad_utf8], wait).await;
    assert_eq!(o.code, Code::InvalidArgument, "{o:?}");
    // Larger than the server's message limit.
    let mut big = vec![0x0a];
    let n = 100_000usize;
    big.extend_from_slice(&[(n as u8) | 0x80, ((n >> 7) as u8) | 0x80, (n >> 14) as u8]);
    big.extend(std::iter::repeat_n(0u8, n));
    let o = raw::call(&sb.channel, Some(&tok), SESSION, "Join", vec![Bytes::from(big)], wait).await;
    assert_eq!(o.code, Code::ResourceExhausted, "{o:?}");
    sb.stop().await;
}
