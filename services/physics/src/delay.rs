//! Communication delay t_del: a ring buffer of the robots' measured snapshots.

/// Ring buffer of `capacity` snapshots; the oldest is what neighbours receive.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayLine<T: Clone> {
    slots: Vec<T>,
    head: usize,
}

impl<T: Clone> DelayLine<T> {
    /// A delay line of `delay_steps` steps, pre-filled with `initial`.
    pub fn new(delay_steps: usize, initial: T) -> Self {
        Self {
            slots: vec![initial; delay_steps + 1],
            head: 0,
        }
    }

    /// Pushes the newest snapshot and returns the one `delay_steps` steps old.
    pub fn push(&mut self, value: T) -> &T {
        self.slots[self.head] = value;
        self.head = (self.head + 1) % self.slots.len();
        &self.slots[self.head]
    }

    /// The snapshot `delay_steps` old (the next to be overwritten).
    pub fn oldest(&self) -> &T {
        &self.slots[self.head]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_by_the_given_number_of_steps() {
        let mut d = DelayLine::new(2, 0);
        assert_eq!(*d.push(1), 0);
        assert_eq!(*d.push(2), 0);
        assert_eq!(*d.push(3), 1);
        assert_eq!(*d.push(4), 2);
        let mut z = DelayLine::new(0, 0);
        assert_eq!(*z.push(5), 5);
    }
}
