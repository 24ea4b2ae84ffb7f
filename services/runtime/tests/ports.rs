//! In-process checks of the runtime's ports: validation on receipt, lockstep waiting, the
//! schema check and run isolation.

use std::time::Duration;

use iceoryx2::prelude::*;
use mpl_runtime::{RunSpec, Runtime, RuntimeError, Wakeup};
use mpl_schema::{Command, SourceId, Topic};

fn spec(tag: &str, wakeup: Wakeup) -> RunSpec {
    RunSpec::new(&format!("test-{tag}-{}", std::process::id()), wakeup).unwrap()
}

#[test]
fn a_message_with_nan_is_counted_and_dropped() {
    for wakeup in [Wakeup::Event, Wakeup::BusyPoll] {
        let spec = spec(&format!("nan-{}", wakeup.name()), wakeup);
        {
            let flocking = Runtime::new(&spec, SourceId::Flocking, "flocking").unwrap();
            let mut physics = Runtime::new(&spec, SourceId::Physics, "physics").unwrap();
            let mut sub = physics.subscriber::<Command>(Topic::Command).unwrap();
            let mut publ = flocking.publisher::<Command>(Topic::Command).unwrap();
            publ.publish(7, 0, |c| {
                c.n_robots = 2;
                c.v_desired[0] = [1.0, 0.0, 0.0];
                c.v_desired[1] = [f64::NAN, 0.0, 0.0];
            })
            .unwrap();
            publ.publish(7, 0, |c| {
                c.n_robots = 2;
                c.v_desired[0] = [1.0, 0.0, 0.0];
                c.v_desired[1] = [2.0, 0.0, 0.0];
            })
            .unwrap();
            let got = physics
                .wait_tick(&mut sub, 7, Some(Duration::from_secs(5)))
                .unwrap();
            assert_eq!(
                got.v_desired[1],
                [2.0, 0.0, 0.0],
                "the NaN message must never be handed out"
            );
            assert_eq!(sub.stats().invalid, 1);
            assert_eq!(sub.stats().received, 1);
        }
        spec.remove_resources();
    }
}

#[test]
fn too_many_robots_is_refused_on_receipt() {
    let spec = spec("count", Wakeup::Event);
    {
        let rt = Runtime::new(&spec, SourceId::Flocking, "flocking").unwrap();
        let mut sub = rt.subscriber::<Command>(Topic::Command).unwrap();
        let mut publ = rt.publisher::<Command>(Topic::Command).unwrap();
        publ.publish(1, 0, |c| c.n_robots = 5000).unwrap();
        assert!(sub.try_recv().unwrap().is_none());
        assert_eq!(sub.stats().invalid, 1);
    }
    spec.remove_resources();
}

#[test]
fn a_peer_with_another_schema_is_refused_with_both_hashes() {
    let spec = spec("schema", Wakeup::Event);
    let config = spec.iceoryx_config().unwrap();
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .unwrap();
    // A service as a build with another schema would have created it.
    let _other = node
        .service_builder(&"mpl/command".try_into().unwrap())
        .publish_subscribe::<Command>()
        .create_with_attributes(
            &AttributeSpecifier::new()
                .define(
                    &"mpl.schema".try_into().unwrap(),
                    &"00000000deadbeef".try_into().unwrap(),
                )
                .unwrap(),
        )
        .unwrap();
    let rt = Runtime::new(&spec, SourceId::Physics, "physics").unwrap();
    match rt.subscriber::<Command>(Topic::Command) {
        Err(RuntimeError::SchemaMismatch { theirs, ours, .. }) => {
            assert_eq!(theirs, "00000000deadbeef");
            assert_eq!(ours, mpl_schema::schema_hash());
            let msg = RuntimeError::SchemaMismatch {
                topic: "command".into(),
                ours: ours.clone(),
                theirs: theirs.clone(),
            }
            .to_string();
            assert!(msg.contains(&ours) && msg.contains(&theirs), "{msg}");
        }
        Err(e) => panic!("expected a schema mismatch, got {e}"),
        Ok(_) => panic!("a service from another schema must be refused"),
    }
    drop(rt);
    drop(_other);
    drop(node);
    spec.remove_resources();
}

#[test]
fn two_runs_never_see_each_other() {
    let a = spec("iso-a", Wakeup::Event);
    let b = spec("iso-b", Wakeup::Event);
    assert_ne!(a.prefix(), b.prefix());
    {
        let ra = Runtime::new(&a, SourceId::Flocking, "flocking").unwrap();
        let rb = Runtime::new(&b, SourceId::Physics, "physics").unwrap();
        let mut pa = ra.publisher::<Command>(Topic::Command).unwrap();
        let mut sb = rb.subscriber::<Command>(Topic::Command).unwrap();
        pa.publish(1, 0, |c| c.n_robots = 1).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert!(sb.try_recv().unwrap().is_none());
    }
    a.remove_resources();
    b.remove_resources();
    assert!(a.resources().is_empty() && b.resources().is_empty());
}
