"""``vpg train --bags``: training and scoring from recorded MCAP bags."""
