use super::*;

fn ev(ts: &[i64]) -> Events {
    let n = ts.len();
    Events::from_arrays(vec![1; n], vec![2; n], ts.to_vec(), vec![1; n]).unwrap()
}

#[test]
fn window_is_half_open() {
    let e = ev(&[0, 5, 10, 10, 15, 20]);
    assert_eq!(e.window_range(Micros(5), Micros(15)), 1..4);
    assert_eq!(e.window(Micros(10), Micros(11)).t, vec![10, 10]);
    assert!(e.window(Micros(30), Micros(40)).is_empty());
    assert!(e.window(Micros(15), Micros(5)).is_empty());
}

#[test]
fn validation_catches_unsorted_and_outside() {
    assert_eq!(
        ev(&[0, 3, 2]).validate_sorted(),
        Err(EventsError::Unsorted {
            index: 2,
            prev: 3,
            t: 2
        })
    );
    let e = ev(&[0, 1]);
    assert!(e.validate(SensorSize::new(2, 3)).is_ok());
    assert!(matches!(
        e.validate(SensorSize::new(2, 2)),
        Err(EventsError::OutOfSensor { index: 0, .. })
    ));
    assert!(Events::from_arrays(vec![0], vec![], vec![0], vec![0]).is_err());
}

#[test]
fn kmerge_sorted_with_stable_ties() {
    let a = ev(&[0, 2, 2, 7]);
    let mut b = ev(&[2, 3, 9]);
    b.x = vec![9, 9, 9];
    let (m, src) = kmerge_by_index(&[&a, &b]);
    assert_eq!(m.t, vec![0, 2, 2, 2, 3, 7, 9]);
    assert_eq!(src, vec![0, 0, 0, 1, 1, 0, 1]);
    assert!(m.validate_sorted().is_ok());
    assert!(kmerge(&[]).is_empty());
}

#[test]
fn retain_keeps_order() {
    let mut e = ev(&[0, 1, 2, 3, 4]);
    e.retain_by_index(|i| i % 2 == 0);
    assert_eq!(e.t, vec![0, 2, 4]);
    assert_eq!(e.len(), e.x.len());
}
