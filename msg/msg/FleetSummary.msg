# What one node of a fleet holds, per origin, on /stork_fleet/<fleet.name>/summaries (reliable,
# volatile), every fleet.summary_period seconds: a node holding records of an origin that the
# summary lacks writes them again, so a node catches up beyond what DDS durability keeps.
# The node summarising.
string origin
# Per origin of records held: its name, how many of its records are held, and the latest
# stamp among them (nanoseconds, counter).
string[] origins
uint32[] counts
uint64[] latest_stamp_ns
uint32[] latest_stamp_counter
