//! In-process checks of the runtime's ports: validation on receipt, lockstep waiting, the
//! schema check and run isolation.

use std::time::Duration;

use iceoryx2::prelude::*;
use mpl_runtime::{RunSpec, Runtime, RuntimeError, WaitError, Wakeup};
use mpl_schema::{Command, Preference, SourceId, Topic};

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
    // As a launcher would have made them before any node of the run (else the plain node
    // below would create iceoryx2's node counter world-writable, and the run is refused).
    spec.claim_root().unwrap();
    mpl_runtime::private::create_node_counter(&config).unwrap();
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

#[test]
fn a_periodic_subscriber_is_woken_only_on_its_ticks_and_finds_the_others_queued() {
    let spec = spec("every", Wakeup::Event);
    {
        let flocking = Runtime::new(&spec, SourceId::Flocking, "flocking").unwrap();
        let physics = Runtime::new(&spec, SourceId::Physics, "physics").unwrap();
        let mut every = physics
            .subscriber_woken_every::<Command>(Topic::Command, 16, 5)
            .unwrap();
        let plain = physics.subscriber::<Command>(Topic::Command).unwrap();
        let mut publ = flocking
            .publisher_waking_every::<Command>(Topic::Command, 5)
            .unwrap();
        publ.publish(0, 0, |c| c.n_robots = 1).unwrap();
        assert!(
            every.take_wakeups().unwrap() > 0,
            "tick 0 is a multiple of 5"
        );
        assert!(plain.take_wakeups().unwrap() > 0);
        for tick in 1..5 {
            publ.publish(tick, 0, |c| c.n_robots = 1).unwrap();
            assert!(
                plain.take_wakeups().unwrap() > 0,
                "tick {tick} wakes every reader"
            );
        }
        assert_eq!(
            every.take_wakeups().unwrap(),
            0,
            "ticks 1-4 must not wake it"
        );
        publ.publish(5, 0, |c| c.n_robots = 1).unwrap();
        assert!(every.take_wakeups().unwrap() > 0, "tick 5 must wake it");
        // Tick 5 again (a resend) wakes it too.
        publ.publish(5, 0, |c| c.n_robots = 1).unwrap();
        assert!(
            every.take_wakeups().unwrap() > 0,
            "a repeated tick must wake it"
        );
        let mut got = Vec::new();
        while let Some(m) = every.try_recv().unwrap() {
            got.push(m.header.tick);
        }
        assert_eq!(
            got,
            vec![0, 1, 2, 3, 4, 5, 5],
            "every message is still queued"
        );
    }
    spec.remove_resources();
}

#[test]
fn a_wait_woken_by_a_companion_takes_its_message_and_leaves_the_companion_queued() {
    for wakeup in [Wakeup::Event, Wakeup::BusyPoll] {
        let spec = spec(&format!("woken-by-{}", wakeup.name()), wakeup);
        {
            let physics = Runtime::new(&spec, SourceId::Physics, "physics").unwrap();
            let learner = Runtime::new(&spec, SourceId::Learner, "learner").unwrap();
            let mut flocking = Runtime::new(&spec, SourceId::Flocking, "flocking").unwrap();
            let mut states = flocking.subscriber::<Command>(Topic::Command).unwrap();
            let mut prefs = flocking
                .subscriber::<Preference>(Topic::Preference)
                .unwrap();
            let mut state_pub = physics.publisher::<Command>(Topic::Command).unwrap();
            let mut pref_pub = learner.publisher::<Preference>(Topic::Preference).unwrap();
            // The state of tick 3, then the learner's answer to it.
            state_pub.publish(3, 0, |c| c.n_robots = 1).unwrap();
            pref_pub.publish(3, 0, |p| p.h = [0.5; 4]).unwrap();
            let got = flocking
                .wait_for_woken_by(&mut states, &prefs, Some(Duration::from_secs(5)), |m| {
                    m.header.tick == 3
                })
                .unwrap();
            assert_eq!(got.header.tick, 3);
            drop(got);
            let answer = prefs.try_recv().unwrap().expect("Ĥ must stay queued");
            assert_eq!((answer.header.tick, answer.h), (3, [0.5; 4]));
            drop(answer);
            // Nothing of tick 4 is queued: the wait ends at its limit, with the topic named.
            match flocking.wait_for_woken_by(
                &mut states,
                &prefs,
                Some(Duration::from_millis(100)),
                |m| m.header.tick == 4,
            ) {
                Err(WaitError::Timeout { topic, .. }) => assert_eq!(topic, "command"),
                other => panic!("expected a timeout, got {:?}", other.map(|m| m.header.tick)),
            }
        }
        spec.remove_resources();
    }
}
