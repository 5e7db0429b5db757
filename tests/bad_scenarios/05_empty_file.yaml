# expect: expected a mapping, found nothing (null)
